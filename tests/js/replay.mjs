#!/usr/bin/env node
// Independent oracle: load a .glb/.gltf with three.js's own GLTFLoader, play one animation clip
// with three's AnimationMixer and print every mesh vertex's world position as three renders it.
//
// Usage:
//   node replay.mjs FILE [--times t0,t1,...] [--clip NAME | --clip-index N] [--nodes]
//                        [--bin OUT.bin]
//   node replay.mjs FILE --info
//
// Output (one JSON object on stdout):
//   {file, clip, clipIndex, duration, times,
//    meshes: [{name, node, mesh, primitive, isSkinned, vertexCount, morphTargetCount,
//              positions}],
//    nodes?: [{index, name, world}]}
//   * clip: three's clip name (glTF animation name, or "animation_<i>" when unnamed), or null when
//     the file has no animation; then every time shows the rest pose (the nodes' own TRS).
//   * meshes: every THREE.Mesh / SkinnedMesh of the default scene, in scene traversal order (one
//     per glTF primitive). node/mesh/primitive are the glTF indices (from parser.associations).
//   * positions: one FLAT array per time, [x0, y0, z0, x1, y1, z1, ...] (3 * vertexCount numbers,
//     float64 printed with shortest round-trip precision). Vertex i is element i of the
//     primitive's POSITION accessor (GLTFLoader keeps accessor order).
//   * --bin OUT.bin: positions are not put in the JSON; instead every mesh gets
//     {binOffset (bytes), shape: [T, V, 3]} and OUT.bin holds the float64 little-endian values,
//     mesh after mesh, time-major. Use this for big meshes.
//   * --nodes: also give each glTF node's world matrix per time (16 numbers, column-major, as
//     THREE.Matrix4.elements), with `index` the glTF node index.
//   * --info: no replay, print {file, animations: [{index, name, duration, tracks: [{name, type,
//     interpolation, timesLength, valuesLength}]}], meshes: [{name, node, mesh, primitive,
//     vertexCount, isSkinned, boneCount, morphTargetCount, bindMode, bindMatrix, matrixWorld}]}.
//
// What a vertex's world position is here (three r187, src/objects/SkinnedMesh.js and the
// skinning_vertex / project_vertex shader chunks):
//   rendered = matrixWorld * bindMatrixInverse * sum_k w_k * (bone_k.matrixWorld * boneInverse_k)
//              * bindMatrix * morphed(v)
//   morphed(v) = v + sum_i influence_i * delta_i   (GLTFLoader sets morphTargetsRelative = true)
// Mesh.getVertexPosition() computes morph + skinning on the CPU exactly like the shader (minus the
// float32 GPU arithmetic); we then apply matrixWorld like modelViewMatrix does (camera aside).
// GLTFLoader binds every skinned mesh with mesh.bind(skeleton, IDENTITY) and keeps the default
// AttachedBindMode, in which SkinnedMesh.updateMatrixWorld() resets bindMatrixInverse to
// inverse(matrixWorld). The skinned mesh node's own world transform therefore cancels and
//   rendered = sum_k w_k * jointWorld_k * inverseBindMatrix_k * morphed(v)
// which is the glTF 2.0 rule (the skinned mesh node's transform is ignored).
//
// EXT_meshopt_compression buffer views are decoded by the meshopt decoder three ships
// (examples/jsm/libs/meshopt_decoder.module.js, set with loader.setMeshoptDecoder); decoded bytes
// are what the accessors read, so everything above holds for compressed files too.
// KHR_mesh_quantization is native in GLTFLoader (normalized attributes are read through
// BufferAttribute.getX, which denormalizes as glTF says).
//
// No network is used: external buffers are read from disk relative to FILE's folder, data: URIs
// are decoded locally, and images are never decoded (each texture becomes an empty THREE.Texture;
// textures do not affect positions).
//
// Exit code 0 on success, 1 on any failure (message on stderr).

import { readFileSync, openSync, writeSync, closeSync } from 'node:fs';
import path from 'node:path';
import { fileURLToPath, pathToFileURL } from 'node:url';

import * as THREE from 'three';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import { MeshoptDecoder } from 'three/examples/jsm/libs/meshopt_decoder.module.js';

// --- Node environment shims -------------------------------------------------------------------

// three logs through console.*; keep stdout for our JSON only.
console.log = console.info = console.debug = ( ...args ) => console.error( ...args );

// GLTFLoader.loadImageSource() reads `self.URL` synchronously (browser global).
if ( typeof globalThis.self === 'undefined' ) globalThis.self = globalThis;

// three's FileLoader reports download progress with the browser-only ProgressEvent.
if ( typeof globalThis.ProgressEvent === 'undefined' ) {

	globalThis.ProgressEvent = class ProgressEvent extends Event {

		constructor( type, init = {} ) {

			super( type );
			this.lengthComputable = init.lengthComputable === true;
			this.loaded = init.loaded ?? 0;
			this.total = init.total ?? 0;

		}

	};

}

// three's FileLoader loads buffers with fetch(new Request(url)). Serve file: URLs from disk and
// data: URLs with Node's own fetch (decoded locally); refuse everything else (no network).
const nodeFetch = globalThis.fetch;
globalThis.fetch = async function ( input, init ) {

	const url = typeof input === 'string' ? input : input.url;
	if ( url.startsWith( 'file:' ) ) {

		const bytes = readFileSync( fileURLToPath( url ) );
		return new Response( bytes, { status: 200 } );

	}

	if ( url.startsWith( 'data:' ) ) return nodeFetch( input, init );
	throw new TypeError( `replay.mjs: refusing to fetch ${url} (network disabled)` );

};

// --- arguments ----------------------------------------------------------------------------------

function fail( msg ) {

	process.stderr.write( `replay.mjs: ${msg}\n` );
	process.exit( 1 );

}

function parseArgs( argv ) {

	const opts = { file: null, times: [ 0 ], clip: null, clipIndex: null, info: false, nodes: false,
		bin: null };
	for ( let i = 0; i < argv.length; i ++ ) {

		const a = argv[ i ];
		const next = () => {

			if ( i + 1 >= argv.length ) fail( `${a} needs a value` );
			return argv[ ++ i ];

		};

		if ( a === '--times' ) {

			const s = next().trim();
			opts.times = s === '' ? [] : s.split( ',' ).map( ( x ) => {

				const t = Number( x );
				if ( x.trim() === '' || ! Number.isFinite( t ) ) fail( `bad time ${JSON.stringify( x )}` );
				return t;

			} );

		} else if ( a === '--clip' ) opts.clip = next();
		else if ( a === '--clip-index' ) {

			opts.clipIndex = Number( next() );
			if ( ! Number.isInteger( opts.clipIndex ) || opts.clipIndex < 0 ) fail( 'bad --clip-index' );

		} else if ( a === '--info' ) opts.info = true;
		else if ( a === '--nodes' ) opts.nodes = true;
		else if ( a === '--bin' ) opts.bin = next();
		else if ( a.startsWith( '--' ) ) fail( `unknown option ${a}` );
		else if ( opts.file === null ) opts.file = a;
		else fail( `unexpected argument ${a}` );

	}

	if ( opts.file === null ) {

		fail( 'usage: node replay.mjs FILE [--times t0,t1,...] [--clip NAME | --clip-index N] ' +
			'[--nodes] [--bin OUT.bin] | FILE --info' );

	}

	if ( opts.clip !== null && opts.clipIndex !== null ) fail( '--clip and --clip-index exclude each other' );
	return opts;

}

// --- loading ------------------------------------------------------------------------------------

async function load( file ) {

	const full = path.resolve( file );
	const dir = path.dirname( full );

	const manager = new THREE.LoadingManager();
	// Relative glTF URIs (percent-encoded) -> file: URL next to the asset.
	manager.setURLModifier( ( url ) => {

		if ( /^[a-z][a-z0-9+.-]*:/i.test( url ) || url.startsWith( '//' ) ) return url;
		return pathToFileURL( path.resolve( dir, decodeURIComponent( url ) ) ).href;

	} );

	const loader = new GLTFLoader( manager );
	loader.setMeshoptDecoder( MeshoptDecoder );
	// Never decode images: an empty Texture per glTF texture.
	loader.register( ( parser ) => {

		parser.textureLoader = {
			load( url, onLoad ) {

				onLoad( new THREE.Texture() );

			},
			setPriority() {},
			setCache() {},
		};
		return { name: 'skin2gltf_replay_no_images' };

	} );

	const bytes = readFileSync( full );
	const ab = bytes.buffer.slice( bytes.byteOffset, bytes.byteOffset + bytes.byteLength );
	const gltf = await loader.parseAsync( ab, '' );
	return gltf;

}

function indicesOf( parser, object ) {

	const a = parser.associations.get( object ) || {};
	let node = a.nodes;
	// A multi-primitive mesh is a Group (the node) holding one Mesh per primitive.
	if ( node === undefined && object.parent ) {

		const pa = parser.associations.get( object.parent );
		if ( pa && pa.nodes !== undefined ) node = pa.nodes;

	}

	return { node: node ?? null, mesh: a.meshes ?? null, primitive: a.primitives ?? null };

}

function collectMeshes( root ) {

	const meshes = [];
	if ( ! root ) return meshes;
	root.traverse( ( o ) => {

		if ( o.isMesh ) meshes.push( o );

	} );
	return meshes;

}

function collectNodes( parser, root ) {

	const nodes = [];
	if ( ! root ) return nodes;
	root.traverse( ( o ) => {

		const a = parser.associations.get( o );
		if ( a && a.nodes !== undefined ) nodes.push( { index: a.nodes, object: o } );

	} );
	return nodes;

}

// --- modes --------------------------------------------------------------------------------------

function info( file, gltf ) {

	const parser = gltf.parser;
	const root = gltf.scene;
	root?.updateMatrixWorld( true );
	return {
		file,
		animations: gltf.animations.map( ( clip, index ) => ( {
			index,
			name: clip.name,
			duration: clip.duration,
			tracks: clip.tracks.map( ( t ) => ( {
				name: t.name,
				type: t.ValueTypeName,
				interpolation: t.getInterpolation(),
				timesLength: t.times.length,
				valuesLength: t.values.length,
			} ) ),
		} ) ),
		meshes: collectMeshes( root ).map( ( m ) => ( {
			name: m.name,
			...indicesOf( parser, m ),
			vertexCount: m.geometry.attributes.position.count,
			isSkinned: m.isSkinnedMesh === true,
			boneCount: m.isSkinnedMesh ? m.skeleton.bones.length : 0,
			morphTargetCount: ( m.geometry.morphAttributes.position || [] ).length,
			bindMode: m.isSkinnedMesh ? m.bindMode : null,
			bindMatrix: m.isSkinnedMesh ? Array.from( m.bindMatrix.elements ) : null,
			matrixWorld: Array.from( m.matrixWorld.elements ),
		} ) ),
	};

}

function pickClip( gltf, opts ) {

	const clips = gltf.animations;
	if ( opts.clip !== null ) {

		const i = clips.findIndex( ( c ) => c.name === opts.clip );
		if ( i < 0 ) fail( `no clip named ${JSON.stringify( opts.clip )}; have ${JSON.stringify( clips.map( ( c ) => c.name ) )}` );
		return i;

	}

	if ( opts.clipIndex !== null ) {

		if ( opts.clipIndex >= clips.length ) fail( `--clip-index ${opts.clipIndex} but the file has ${clips.length} clip(s)` );
		return opts.clipIndex;

	}

	return clips.length > 0 ? 0 : null;

}

function replay( file, gltf, opts ) {

	const parser = gltf.parser;
	const root = gltf.scene;
	const clipIndex = pickClip( gltf, opts );
	const clip = clipIndex === null ? null : gltf.animations[ clipIndex ];

	let mixer = null;
	let action = null;
	if ( clip !== null && root ) {

		mixer = new THREE.AnimationMixer( root );
		action = mixer.clipAction( clip );
		// LoopOnce + clamp: t >= duration gives the last key (LoopRepeat would wrap to the first),
		// t <= 0 gives the first key, as glTF's sampler clamping says.
		action.setLoop( THREE.LoopOnce, 1 );
		action.clampWhenFinished = true;
		action.play();

	}

	const meshes = collectMeshes( root );
	const nodes = opts.nodes ? collectNodes( parser, root ) : [];
	const T = opts.times.length;
	const perMesh = meshes.map( ( m ) => new Float64Array( T * 3 * m.geometry.attributes.position.count ) );
	const nodeWorld = nodes.map( () => [] );
	const v = new THREE.Vector3();

	opts.times.forEach( ( t, ti ) => {

		if ( mixer !== null ) {

			// A finished LoopOnce action stays paused; reset() un-pauses it and rewinds, then
			// setTime() zeroes the clocks and advances by exactly t.
			action.reset();
			mixer.setTime( t );

		}

		root?.updateMatrixWorld( true );

		meshes.forEach( ( m, mi ) => {

			const out = perMesh[ mi ];
			const n = m.geometry.attributes.position.count;
			const base = ti * 3 * n;
			for ( let i = 0; i < n; i ++ ) {

				// morph targets, then (SkinnedMesh) bindMatrix / bones / bindMatrixInverse.
				m.getVertexPosition( i, v );
				v.applyMatrix4( m.matrixWorld );
				out[ base + 3 * i ] = v.x;
				out[ base + 3 * i + 1 ] = v.y;
				out[ base + 3 * i + 2 ] = v.z;

			}

		} );

		nodes.forEach( ( nd, k ) => nodeWorld[ k ].push( Array.from( nd.object.matrixWorld.elements ) ) );

	} );

	const result = {
		file,
		clip: clip ? clip.name : null,
		clipIndex,
		duration: clip ? clip.duration : 0,
		times: opts.times,
		meshes: [],
	};

	let fd = null;
	let offset = 0;
	if ( opts.bin !== null ) fd = openSync( opts.bin, 'w' );
	meshes.forEach( ( m, mi ) => {

		const n = m.geometry.attributes.position.count;
		const entry = {
			name: m.name,
			...indicesOf( parser, m ),
			isSkinned: m.isSkinnedMesh === true,
			vertexCount: n,
			morphTargetCount: ( m.geometry.morphAttributes.position || [] ).length,
		};
		const arr = perMesh[ mi ];
		if ( fd !== null ) {

			const buf = Buffer.from( arr.buffer, arr.byteOffset, arr.byteLength );
			writeSync( fd, buf, 0, buf.length, offset );
			entry.binOffset = offset;
			entry.shape = [ T, n, 3 ];
			offset += buf.length;

		} else {

			entry.positions = [];
			for ( let ti = 0; ti < T; ti ++ ) {

				entry.positions.push( Array.from( arr.subarray( ti * 3 * n, ( ti + 1 ) * 3 * n ) ) );

			}

		}

		result.meshes.push( entry );

	} );
	if ( fd !== null ) closeSync( fd );

	if ( opts.nodes ) {

		result.nodes = nodes.map( ( nd, k ) => ( { index: nd.index, name: nd.object.name, world: nodeWorld[ k ] } ) );

	}

	return result;

}

async function main() {

	const opts = parseArgs( process.argv.slice( 2 ) );
	const gltf = await load( opts.file );
	const result = opts.info ? info( opts.file, gltf ) : replay( opts.file, gltf, opts );
	process.stdout.write( JSON.stringify( result ) + '\n' );

}

main().catch( ( err ) => fail( err && err.stack ? err.stack : String( err ) ) );
