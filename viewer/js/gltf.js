// Opening a glTF file (.gltf or .glb) in the viewer, with three.js's
// GLTFLoader: its scenes are shown and its first animation, if any, played
// on the viewer's clock. Kept apart from the rest of the viewer, which
// draws the JSON answer of POST /v1/plan: this is the way in for a glTF
// export of an answer (`viapoint plan --gltf`), which the browser test opens.

import * as THREE from 'three';
import { GLTFLoader } from '/viewer/assets/vendor/three/examples/jsm/loaders/GLTFLoader.js';

let current = null;

/**
 * Loads the glTF at `url` (an object URL of a dropped file works) into
 * `view` (scene.js's View), replacing any glTF shown before.
 * Resolves to `{ scene, animations, seek(t), duration, bounds() }`: `seek(t)`
 * poses the first animation at `t` seconds; the viewer frames `bounds()`.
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
    /** The scene's bounding box at its first pose, `{min, max}` as arrays, or null when it is empty. */
    bounds() {
      mixer.setTime(0);
      gltf.scene.updateMatrixWorld(true);
      const box = new THREE.Box3().setFromObject(gltf.scene);
      return box.isEmpty() ? null : { min: box.min.toArray(), max: box.max.toArray() };
    },
    seek(t) {
      mixer.setTime(t);
      view.requestRender();
    },
  };
  view.requestRender();
  return current;
}
