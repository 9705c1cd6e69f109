// Vertex positions of a skinned, morphing glTF as three.js computes them, frame by frame.
// Shared by the Node tool (player/tools/gltf_positions.mjs) and the browser test page: the
// positions come from three itself - the AnimationMixer sets the joints and the morph weights,
// SkinnedMesh.getVertexPosition adds the morph targets and applies the bone transforms (the CPU
// twin of three's skinning shader), and the mesh's world matrix places the result.
import * as THREE from 'three';

/** The first SkinnedMesh (or Mesh) of a loaded glTF scene. */
export function findMesh(root) {
  let found = null;
  root.traverse((o) => { if (!found && o.isSkinnedMesh) found = o; });
  if (!found) root.traverse((o) => { if (!found && o.isMesh) found = o; });
  return found;
}

/** The keyframe times of a clip (the first track's; every track of a skingim export has the same). */
export function keyframeTimes(clip) {
  let best = [];
  for (const t of clip.tracks) if (t.times.length > best.length) best = t.times;
  return Array.from(best);
}

/**
 * Positions of every requested frame: Float32Array (frames.length * n * 3), world space.
 * @param {object} gltf GLTFLoader result
 * @param {number[]} [frames] keyframe indices (default: all)
 */
export function framePositions(gltf, frames) {
  const scene = gltf.scene;
  const mesh = findMesh(scene);
  if (!mesh) throw new Error('no mesh in the glTF');
  const clip = gltf.animations[0];
  const times = clip ? keyframeTimes(clip) : [0];
  const list = frames || times.map((_, k) => k);
  const mixer = new THREE.AnimationMixer(scene);
  if (clip) {
    // played once and held: setTime(duration) is the last keyframe, not frame 0 of a new loop
    const action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
  }
  const n = mesh.geometry.attributes.position.count;
  const out = new Float32Array(list.length * n * 3);
  const v = new THREE.Vector3();
  list.forEach((k, f) => {
    mixer.setTime(times[k]);
    scene.updateMatrixWorld(true);
    if (mesh.skeleton) mesh.skeleton.update();
    for (let i = 0; i < n; i++) {
      mesh.getVertexPosition(i, v);
      v.applyMatrix4(mesh.matrixWorld);
      out[(f * n + i) * 3] = v.x;
      out[(f * n + i) * 3 + 1] = v.y;
      out[(f * n + i) * 3 + 2] = v.z;
    }
  });
  return { positions: out, vertices: n, frames: list, times: list.map((k) => times[k]) };
}
