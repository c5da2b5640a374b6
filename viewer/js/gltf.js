// Opening a glTF file (.gltf or .glb) in the viewer, with three.js's
// GLTFLoader: its scenes are shown and its first animation, if any, played
// on the viewer's clock. Kept apart from the rest of the viewer, which
// draws the JSON answer of POST /v1/plan: this is the way in for a glTF
// export of an answer. Not yet exercised by the browser test (no such
// export ships yet); see docs/viewer.md.

import * as THREE from 'three';
import { GLTFLoader } from '/viewer/assets/vendor/three/examples/jsm/loaders/GLTFLoader.js';

let current = null;

/**
 * Loads the glTF at `url` (an object URL of a dropped file works) into
 * `view` (scene.js's View), replacing any glTF shown before.
 * Resolves to `{ scene, animations, seek(t), duration }`: `seek(t)` poses
 * the first animation at `t` seconds.
 */
export async function loadGltf(url, view) {
  const gltf = await new GLTFLoader().loadAsync(url);
  if (current) view.world.remove(current.scene);
  const mixer = new THREE.AnimationMixer(gltf.scene);
  const clip = gltf.animations[0];
  if (clip) {
    // The viewer's clock sets the time: hold the last pose at the end, no wrap.
    const action = mixer.clipAction(clip);
    action.setLoop(THREE.LoopOnce, 1);
    action.clampWhenFinished = true;
    action.play();
  }
  view.world.add(gltf.scene);
  current = {
    scene: gltf.scene,
    animations: gltf.animations,
    duration: clip ? clip.duration : 0,
    seek(t) {
      mixer.setTime(t);
      view.requestRender();
    },
  };
  view.requestRender();
  return current;
}
