#!/usr/bin/env node
// Independent oracle: read a .bvh with three.js's own BVHLoader and print every joint's world
// matrix at the given times, as three's bones place them.
//
// Usage: node bvh.mjs FILE --times t0,t1,...
// Output (one JSON object on stdout):
//   {file, roots, duration, names: [...], world: [[16 numbers per bone] per time]}
//   * names/world: every bone BVHLoader makes (End Sites included, named "ENDSITE"), in file
//     order; the 16 numbers are THREE.Matrix4.elements (column-major).
//
// How BVHLoader is used, and why (three r187, examples/jsm/loaders/BVHLoader.js):
//   * It reads one ROOT only (after the first root's block it expects MOTION). A file with
//     several roots is given to it with the roots wrapped in one extra ROOT that has no channels
//     and a zero OFFSET (the frame values are unchanged: that root has none); its bone is dropped
//     from the output, and `roots` says how many roots the file has.
//   * Its tracks are named `<bone name>.position` / `.quaternion`, and names such as
//     `mixamorig:Hips` cannot be bound by three's PropertyBinding (':' is reserved), so the clip
//     is not played through an AnimationMixer: each track's own interpolant (the one the mixer
//     would use: linear for positions, QuaternionLinearInterpolant's slerp for rotations, clamped
//     outside the keys) is evaluated at each time and put on its bone, then the bones' world
//     matrices are updated.
//   * Keyframe tracks store float32 by default; they are switched to float64 here so that the
//     comparison measures the BVH semantics, not float32 rounding.
//
// Exit code 0 on success, 1 on any failure (message on stderr).

import { readFileSync } from 'node:fs';

import * as THREE from 'three';
import { BVHLoader } from 'three/examples/jsm/loaders/BVHLoader.js';

console.log = console.info = console.debug = console.warn = ( ...args ) => console.error( ...args );
let complaints = 0;
const consoleError = console.error;
console.error = ( ...args ) => {

	if ( String( args[ 0 ] ).startsWith( 'THREE.BVHLoader' ) ) complaints ++;
	consoleError( ...args );

};

function fail( msg ) {

	process.stderr.write( `bvh.mjs: ${msg}\n` );
	process.exit( 1 );

}

const argv = process.argv.slice( 2 );
let file = null;
let times = [ 0 ];
for ( let i = 0; i < argv.length; i ++ ) {

	if ( argv[ i ] === '--times' ) times = argv[ ++ i ].split( ',' ).map( Number );
	else if ( file === null ) file = argv[ i ];
	else fail( `unexpected argument ${argv[ i ]}` );

}

if ( file === null ) fail( 'usage: node bvh.mjs FILE --times t0,t1,...' );

THREE.KeyframeTrack.prototype.TimeBufferType = Float64Array;
THREE.KeyframeTrack.prototype.ValueBufferType = Float64Array;

let text = readFileSync( file, 'utf8' );
const lines = text.split( /\r?\n/ );
const motion = lines.findIndex( ( l ) => l.trim().toUpperCase() === 'MOTION' );
const rootLines = lines.slice( 0, motion ).map( ( l, i ) => [ l.trim(), i ] )
	.filter( ( [ l ] ) => /^ROOT\s/i.test( l ) ).map( ( [ , i ] ) => i );
if ( rootLines.length > 1 ) {

	for ( const i of rootLines ) lines[ i ] = lines[ i ].replace( /ROOT/i, 'JOINT' );
	lines.splice( motion, 0, '}' );
	lines.splice( rootLines[ 0 ], 0, 'ROOT __roots__', '{', 'OFFSET 0 0 0', 'CHANNELS 0' );
	text = lines.join( '\n' );

}

const { skeleton, clip } = new BVHLoader().parse( text );
if ( complaints ) fail( `BVHLoader complained ${complaints} time(s) about ${file}` );

let bones = skeleton.bones;
const root = bones[ 0 ];
// Tracks come in (position, quaternion) pairs for every bone that is not an End Site, in order.
const targets = [];
let k = 0;
for ( const bone of bones ) {

	const t = clip.tracks[ 2 * k ];
	if ( t !== undefined && t.name === `${bone.name}.position` ) {

		targets.push( [ bone, t.createInterpolant(), clip.tracks[ 2 * k + 1 ].createInterpolant() ] );
		k ++;

	}

}

if ( 2 * k !== clip.tracks.length ) fail( 'could not match the tracks to the bones' );
if ( rootLines.length > 1 ) bones = bones.slice( 1 );

const world = [];
for ( const time of times ) {

	for ( const [ bone, pos, rot ] of targets ) {

		bone.position.fromArray( pos.evaluate( time ) );
		bone.quaternion.fromArray( rot.evaluate( time ) );

	}

	root.updateMatrixWorld( true );
	world.push( bones.map( ( b ) => Array.from( b.matrixWorld.elements ) ) );

}

process.stdout.write( JSON.stringify( {
	file, roots: Math.max( rootLines.length, 1 ), duration: clip.duration,
	names: bones.map( ( b ) => b.name ), world,
} ) );
