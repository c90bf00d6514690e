#!/usr/bin/env node
// Second independent oracle: load a .glb/.gltf with Babylon.js's own glTF loader in a headless
// NullEngine, play one animation group and print every mesh vertex's world position as Babylon
// computes it on the CPU (morph targets, then skinning, then the mesh's world matrix).
//
// Usage and output: exactly those of replay.mjs (FILE [--times t0,t1,...] [--clip NAME |
// --clip-index N] [--bin OUT.bin]), so tests/helpers/oracles.py reads both the same way. Meshes are listed
// in three.js's traversal order (glTF scene nodes depth-first, children in order, a mesh's
// primitives in order), found through the loader's glTF pointer metadata. --nodes and --info are
// three.js's only. --normals (Babylon's only) also writes each vertex's skinned normal, after
// the positions of each mesh (entry.normalsOffset): getNormalsData(true, true) blends the joints'
// matrices and applies the blend's 3x3 part (Vector3.TransformNormal), then the mesh's world
// matrix; we undo the flip and normalise.
//
// What a vertex's world position is here (@babylonjs/core 9.33.1, Meshes/abstractMesh.pure.js
// _getData and Loading glTF 2.0 glTFLoader.pure.js):
//   * the loader turns glTF times into frames at its targetFps (60): frame = t * 60; the group is
//     started and paused, then goToFrame(t * 60) sets every animated property;
//   * skeleton.prepare(true) recomputes the bone matrices, and mesh.getPositionData(true, true)
//     applies morph targets and then CPU skinning with every influence the mesh has (Babylon reads
//     JOINTS_1/WEIGHTS_1 too, where three.js reads only the first four);
//   * the result is multiplied by the mesh's world matrix. Babylon is left-handed: the loader puts
//     the scene under a "__root__" node turned 180 degrees about y and scaled -1 in z, which maps
//     glTF's x to -x. We undo that flip (negate x) so positions are in glTF's own world space.
//
// No network: external buffers are inlined as data: URIs from FILE's folder before loading, and
// materials (hence images) are skipped (they do not move vertices). EXT_meshopt_compression
// buffer views are decoded by meshoptimizer's own decoder from node_modules (npm meshoptimizer,
// the same codec Babylon's MeshoptCompression would fetch from its CDN), given to Babylon as its
// default MeshoptCompression; KHR_mesh_quantization is Babylon's own.
//
// Exit code 0 on success, 1 on any failure (message on stderr).

import { readFileSync, openSync, writeSync, closeSync } from 'node:fs';
import path from 'node:path';

import { NullEngine } from '@babylonjs/core/Engines/nullEngine.js';
import { Scene } from '@babylonjs/core/scene.js';
import { LoadAssetContainerAsync } from '@babylonjs/core/Loading/sceneLoader.js';
import { Vector3 } from '@babylonjs/core/Maths/math.vector.js';
import { Logger } from '@babylonjs/core/Misc/logger.js';
import '@babylonjs/core/Animations/animatable.js';
import '@babylonjs/core/Morph/morphTargetManager.js';
import '@babylonjs/loaders/glTF/2.0/index.js';
import { MeshoptCompression } from '@babylonjs/core/Meshes/Compression/meshoptCompression.js';
import { MeshoptDecoder } from 'meshoptimizer/decoder';

// Babylon's MeshoptCompression.Default would load the decoder by URL (its CDN): decode locally.
MeshoptCompression._Default = {
	async decodeGltfBufferAsync( source, count, stride, mode, filter ) {

		await MeshoptDecoder.ready;
		const target = new Uint8Array( count * stride );
		MeshoptDecoder.decodeGltfBuffer( target, count, stride, source, mode, filter );
		return target;

	},
	dispose() {},
};

// Babylon logs through console.*; keep stdout for our JSON only.
console.log = console.info = console.debug = console.warn = ( ...args ) => console.error( ...args );
Logger.LogLevels = Logger.ErrorLogLevel;

function fail( msg ) {

	process.stderr.write( `replay_babylon.mjs: ${msg}\n` );
	process.exit( 1 );

}

function parseArgs( argv ) {

	const opts = { file: null, times: [ 0 ], clip: null, clipIndex: null, bin: null, normals: false };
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

		} else if ( a === '--bin' ) opts.bin = next();
		else if ( a === '--normals' ) opts.normals = true;
		else if ( a.startsWith( '--' ) ) fail( `unknown option ${a}` );
		else if ( opts.file === null ) opts.file = a;
		else fail( `unexpected argument ${a}` );

	}

	if ( opts.file === null ) fail( 'usage: node replay_babylon.mjs FILE [--times t0,...] [--clip NAME | --clip-index N] [--bin OUT.bin]' );
	if ( opts.clip !== null && opts.clipIndex !== null ) fail( '--clip and --clip-index exclude each other' );
	return opts;

}

// --- reading the file: the JSON (for the traversal order) and bytes Babylon can load alone --------

function readAsset( full ) {

	const bytes = readFileSync( full );
	const dir = path.dirname( full );
	if ( bytes.length >= 12 && bytes.toString( 'latin1', 0, 4 ) === 'glTF' ) {

		const jsonLength = bytes.readUInt32LE( 12 );
		const json = JSON.parse( bytes.toString( 'utf8', 20, 20 + jsonLength ) );
		return { json, data: new Uint8Array( bytes.buffer, bytes.byteOffset, bytes.byteLength ), ext: '.glb' };

	}

	const json = JSON.parse( bytes.toString( 'utf8' ) );
	for ( const buffer of json.buffers || [] ) {

		if ( buffer.uri === undefined || buffer.uri.startsWith( 'data:' ) ) continue;
		if ( /^[a-z][a-z0-9+.-]*:/i.test( buffer.uri ) ) fail( `refusing to fetch ${buffer.uri} (network disabled)` );
		const raw = readFileSync( path.resolve( dir, decodeURIComponent( buffer.uri ) ) );
		buffer.uri = 'data:application/octet-stream;base64,' + raw.toString( 'base64' );

	}

	// Images are never decoded (materials are skipped); drop their URIs so nothing is fetched.
	for ( const image of json.images || [] ) delete image.uri;
	const text = JSON.stringify( json );
	return { json, data: 'data:' + text, ext: '.gltf' };

}

// three.js's order: the default scene's nodes depth-first, each mesh node's primitives in order.
function traversalOrder( json ) {

	const order = [];
	const scene = ( json.scenes || [] )[ json.scene ?? 0 ];
	const visit = ( n ) => {

		const node = json.nodes[ n ];
		if ( node.mesh !== undefined ) {

			json.meshes[ node.mesh ].primitives.forEach( ( _, p ) => order.push( { node: n, mesh: node.mesh, primitive: p } ) );

		}

		( node.children || [] ).forEach( visit );

	};

	( scene ? scene.nodes || [] : [] ).forEach( visit );
	return order;

}

function pointersOf( object ) {

	return object._internalMetadata?.gltf?.pointers || [];

}

// glTF (mesh, primitive) of a Babylon mesh, from the loader's pointer /meshes/m/primitives/p. (A
// skinned mesh is moved under its skeleton's parent, so its node is not its Babylon parent; the
// node comes from the traversal order instead.)
function primitiveOf( mesh ) {

	for ( const p of pointersOf( mesh ) ) {

		const m = /^\/meshes\/(\d+)\/primitives\/(\d+)$/.exec( p );
		if ( m ) return `${m[ 1 ]}/${m[ 2 ]}`;

	}

	return null;

}

// --- replay ---------------------------------------------------------------------------------------

async function main() {

	const opts = parseArgs( process.argv.slice( 2 ) );
	const full = path.resolve( opts.file );
	const asset = readAsset( full );

	const engine = new NullEngine();
	const scene = new Scene( engine );
	const container = await LoadAssetContainerAsync( asset.data, scene, {
		pluginExtension: asset.ext,
		pluginOptions: { gltf: { skipMaterials: true, animationStartMode: 0 /* NONE */ } },
	} );
	container.addAllToScene();

	const groups = container.animationGroups;
	let clipIndex = null;
	if ( opts.clip !== null ) {

		const names = ( asset.json.animations || [] ).map( ( a, i ) => a.name ?? `animation_${i}` );
		clipIndex = names.indexOf( opts.clip );
		if ( clipIndex < 0 ) fail( `no clip named ${JSON.stringify( opts.clip )}; have ${JSON.stringify( names )}` );

	} else if ( opts.clipIndex !== null ) {

		if ( opts.clipIndex >= groups.length ) fail( `--clip-index ${opts.clipIndex} but the file has ${groups.length} clip(s)` );
		clipIndex = opts.clipIndex;

	} else if ( groups.length > 0 ) clipIndex = 0;

	const group = clipIndex === null ? null : groups[ clipIndex ];
	for ( const g of groups ) g.stop();
	if ( group !== null ) {

		group.start( false, 1.0, group.from, group.to );
		group.pause();

	}

	const fps = 60; // the glTF loader's default targetFps
	// Several nodes may use one glTF mesh: the k-th use in traversal order is the k-th Babylon mesh
	// carrying that primitive's pointer.
	const byKey = new Map();
	for ( const m of container.meshes ) {

		const key = primitiveOf( m );
		if ( key === null ) continue;
		if ( ! byKey.has( key ) ) byKey.set( key, [] );
		byKey.get( key ).push( m );

	}

	const order = traversalOrder( asset.json ).map( ( o ) => {

		const list = byKey.get( `${o.mesh}/${o.primitive}` ) || [];
		if ( list.length === 0 ) fail( `Babylon made no mesh for node ${o.node} primitive ${o.primitive}` );
		return { babylon: list.shift(), ...o };

	} );

	const T = opts.times.length;
	const perMesh = order.map( ( e ) => new Float64Array( T * 3 * e.babylon.getTotalVertices() ) );
	const perMeshNormals = opts.normals ? order.map( ( e ) => new Float64Array( T * 3 * e.babylon.getTotalVertices() ) ) : null;
	const v = new Vector3();
	const w = new Vector3();

	opts.times.forEach( ( t, ti ) => {

		if ( group !== null ) group.goToFrame( t * fps );
		for ( const node of scene.transformNodes ) node.computeWorldMatrix( true );
		for ( const m of scene.meshes ) m.computeWorldMatrix( true );
		for ( const s of scene.skeletons ) s.prepare( true );

		order.forEach( ( e, mi ) => {

			const m = e.babylon;
			const data = m.getPositionData( true, true );
			const world = m.getWorldMatrix();
			const out = perMesh[ mi ];
			const n = data.length / 3;
			const base = ti * 3 * n;
			for ( let i = 0; i < n; i ++ ) {

				v.set( data[ 3 * i ], data[ 3 * i + 1 ], data[ 3 * i + 2 ] );
				Vector3.TransformCoordinatesToRef( v, world, w );
				out[ base + 3 * i ] = - w.x; // undo the __root__ handedness flip
				out[ base + 3 * i + 1 ] = w.y;
				out[ base + 3 * i + 2 ] = w.z;

			}
			if ( perMeshNormals === null ) return;
			const nd = m.getNormalsData( true, true );
			if ( nd === null ) fail( `mesh ${m.name} has no normals` );
			const nout = perMeshNormals[ mi ];
			for ( let i = 0; i < n; i ++ ) {

				v.set( nd[ 3 * i ], nd[ 3 * i + 1 ], nd[ 3 * i + 2 ] );
				Vector3.TransformNormalToRef( v, world, w );
				const len = w.length();
				nout[ base + 3 * i ] = - w.x / len;
				nout[ base + 3 * i + 1 ] = w.y / len;
				nout[ base + 3 * i + 2 ] = w.z / len;

			}

		} );

	} );

	const clipName = clipIndex === null ? null : ( asset.json.animations[ clipIndex ].name ?? `animation_${clipIndex}` );
	const result = {
		file: opts.file,
		clip: clipName,
		clipIndex,
		duration: group === null ? 0 : group.to / fps,
		times: opts.times,
		meshes: [],
	};

	let fd = null;
	let offset = 0;
	if ( opts.bin !== null ) fd = openSync( opts.bin, 'w' );
	order.forEach( ( e, mi ) => {

		const m = e.babylon;
		const n = m.getTotalVertices();
		const entry = {
			name: m.name,
			node: e.node,
			mesh: e.mesh,
			primitive: e.primitive,
			isSkinned: m.skeleton != null,
			vertexCount: n,
			morphTargetCount: m.morphTargetManager ? m.morphTargetManager.numTargets : 0,
			numBoneInfluencers: m.numBoneInfluencers,
		};
		const arr = perMesh[ mi ];
		if ( fd !== null ) {

			const buf = Buffer.from( arr.buffer, arr.byteOffset, arr.byteLength );
			writeSync( fd, buf, 0, buf.length, offset );
			entry.binOffset = offset;
			entry.shape = [ T, n, 3 ];
			offset += buf.length;
			if ( perMeshNormals !== null ) {

				const nb = perMeshNormals[ mi ];
				const nbuf = Buffer.from( nb.buffer, nb.byteOffset, nb.byteLength );
				writeSync( fd, nbuf, 0, nbuf.length, offset );
				entry.normalsOffset = offset;
				offset += nbuf.length;

			}

		} else {

			entry.positions = [];
			for ( let ti = 0; ti < T; ti ++ ) entry.positions.push( Array.from( arr.subarray( ti * 3 * n, ( ti + 1 ) * 3 * n ) ) );

		}

		result.meshes.push( entry );

	} );
	if ( fd !== null ) closeSync( fd );
	engine.dispose();
	process.stdout.write( JSON.stringify( result ) + '\n' );

}

main().catch( ( err ) => fail( err && err.stack ? err.stack : String( err ) ) );
