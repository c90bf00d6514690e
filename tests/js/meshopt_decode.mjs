#!/usr/bin/env node
// Independent oracle: decode EXT_meshopt_compression buffer views with the decoder three.js
// ships (three/examples/jsm/libs/meshopt_decoder.module.js), as GLTFLoader does.
//
// Usage: node meshopt_decode.mjs JOBS.json
// JOBS.json: [{data: base64 of the compressed bytes, count, stride, mode, filter}, ...]
// Prints ONE JSON array on stdout: the base64 of each decoded view, in order.

import { readFile } from 'node:fs/promises';
import { MeshoptDecoder } from 'three/examples/jsm/libs/meshopt_decoder.module.js';

const jobs = JSON.parse( await readFile( process.argv[ 2 ], 'utf8' ) );
await MeshoptDecoder.ready;
const out = jobs.map( ( job ) => {

	const source = new Uint8Array( Buffer.from( job.data, 'base64' ) );
	const target = new Uint8Array( job.count * job.stride );
	MeshoptDecoder.decodeGltfBuffer( target, job.count, job.stride, source, job.mode, job.filter || 'NONE' );
	return Buffer.from( target ).toString( 'base64' );

} );
process.stdout.write( JSON.stringify( out ) );
