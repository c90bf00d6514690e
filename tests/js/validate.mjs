#!/usr/bin/env node
// Independent oracle: run the Khronos glTF-Validator on one or more .gltf/.glb files.
//
// Usage: node validate.mjs [--max-issues N] FILE [FILE...]
//
// Prints ONE JSON array on stdout, one object per file, in argument order:
//   {file, uri, validatorVersion, numErrors, numWarnings, numInfos, numHints, truncated,
//    messages: [{code, severity, pointer, message}], info}
// `messages` holds every reported issue: severity 0 error, 1 warning, 2 info, 3 hint. `info` is
// the validator's asset summary (resources with their storage, counts of vertices, skins...).
// External resources (buffers, images) are read from disk relative to the file's folder, so a
// .gltf with a .bin beside it is validated in full; a missing external file shows up as the
// validator's own IO_ERROR issue. Nothing is ever fetched from a network.
//
// Exit code: 0 whenever every file was validated, whatever the issues (the caller asserts);
// 1 only if the script itself failed (bad arguments, unreadable input, validator crash).

import { readFile } from 'node:fs/promises';
import path from 'node:path';
import validator from 'gltf-validator';

function usage() {
	process.stderr.write( 'usage: node validate.mjs [--max-issues N] FILE [FILE...]\n' );
	process.exit( 1 );
}

function parseArgs( argv ) {

	const files = [];
	let maxIssues = 0; // 0 = unlimited, so the counts are exact
	for ( let i = 0; i < argv.length; i ++ ) {

		const a = argv[ i ];
		if ( a === '--max-issues' ) {

			maxIssues = Number.parseInt( argv[ ++ i ], 10 );
			if ( ! Number.isFinite( maxIssues ) || maxIssues < 0 ) usage();

		} else if ( a === '-h' || a === '--help' ) {

			usage();

		} else {

			files.push( a );

		}

	}

	if ( files.length === 0 ) usage();
	return { files, maxIssues };

}

async function validateFile( file, maxIssues ) {

	const full = path.resolve( file );
	const dir = path.dirname( full );
	const bytes = new Uint8Array( await readFile( full ) );

	const report = await validator.validateBytes( bytes, {
		uri: path.basename( full ),
		maxIssues,
		writeTimestamp: false,
		externalResourceFunction: async ( uri ) => {

			// glTF URIs are RFC 3986 references: percent-decode, then resolve against the folder.
			// Only plain relative/absolute paths are read; anything with a scheme is refused (no
			// network). A rejection becomes the validator's IO_ERROR issue.
			if ( /^[a-z][a-z0-9+.-]*:/i.test( uri ) && ! /^[a-z]:[\\/]/i.test( uri ) ) {

				throw new Error( `refusing to load non-file URI ${uri}` );

			}

			const target = path.resolve( dir, decodeURIComponent( uri ) );
			return new Uint8Array( await readFile( target ) );

		},
	} );

	const issues = report.issues;
	const messages = issues.messages
		.map( ( m ) => ( {
			code: m.code,
			severity: m.severity,
			pointer: m.pointer ?? null,
			message: m.message,
			...( m.offset !== undefined ? { offset: m.offset } : {} ),
		} ) );

	return {
		file,
		uri: report.uri,
		validatorVersion: report.validatorVersion,
		numErrors: issues.numErrors,
		numWarnings: issues.numWarnings,
		numInfos: issues.numInfos,
		numHints: issues.numHints,
		truncated: issues.truncated === true,
		messages,
		info: report.info ?? null,
	};

}

async function main() {

	const { files, maxIssues } = parseArgs( process.argv.slice( 2 ) );
	const results = [];
	for ( const f of files ) {

		results.push( await validateFile( f, maxIssues ) );

	}

	process.stdout.write( JSON.stringify( results ) + '\n' );

}

main().catch( ( err ) => {

	process.stderr.write( `validate.mjs: ${err && err.stack ? err.stack : err}\n` );
	process.exit( 1 );

} );
