#!/usr/bin/env node
// Independent oracle: decode every EXT_meshopt_compression buffer view of a .glb with the
// meshopt decoder three.js ships (examples/jsm/libs/meshopt_decoder.module.js), as GLTFLoader's
// EXT_meshopt_compression plugin calls it (decodeGltfBuffer(target, count, byteStride, source,
// mode, filter)), the compressed bytes taken from the GLB binary chunk (buffer 0).
//
// Usage: node meshopt_views.mjs FILE.glb
// Output: one JSON object {bufferViewIndex: hex of the decoded bytes} on stdout.
// Exit code 0 on success, 1 on any failure (message on stderr).

import { readFileSync } from 'node:fs';
import { MeshoptDecoder } from 'three/examples/jsm/libs/meshopt_decoder.module.js';

function fail( msg ) {

	process.stderr.write( `meshopt_views.mjs: ${msg}\n` );
	process.exit( 1 );

}

async function main() {

	const file = process.argv[ 2 ];
	if ( ! file ) fail( 'usage: node meshopt_views.mjs FILE.glb' );
	const data = readFileSync( file );
	if ( data.toString( 'latin1', 0, 4 ) !== 'glTF' ) fail( 'not a GLB' );
	const jsonLength = data.readUInt32LE( 12 );
	const json = JSON.parse( data.toString( 'utf8', 20, 20 + jsonLength ) );
	const binStart = 20 + jsonLength + 8;
	await MeshoptDecoder.ready;
	const out = {};
	( json.bufferViews || [] ).forEach( ( view, index ) => {

		const ext = ( view.extensions || {} ).EXT_meshopt_compression;
		if ( ! ext ) return;
		if ( ext.buffer !== 0 ) fail( `bufferView ${index}: compressed data outside buffer 0` );
		const offset = binStart + ( ext.byteOffset || 0 );
		const source = new Uint8Array( data.buffer, data.byteOffset + offset, ext.byteLength );
		const target = new Uint8Array( ext.count * ext.byteStride );
		MeshoptDecoder.decodeGltfBuffer( target, ext.count, ext.byteStride, source, ext.mode,
			ext.filter );
		out[ index ] = Buffer.from( target ).toString( 'hex' );

	} );
	process.stdout.write( JSON.stringify( out ) + '\n' );

}

main().catch( ( err ) => fail( err && err.stack ? err.stack : String( err ) ) );
