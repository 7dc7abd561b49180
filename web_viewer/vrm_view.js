// VRM avatars in the viewer (three-vrm): load a .vrm (0.x or 1.0) and drive its normalised
// humanoid bones from the stream with the conventions of the VMC output
// (model/retarget/vrm.py canonical_to_vrm): the VRM T-pose is the rest, and per joint
//   L[j] = R[parent] L_can[j] R[j]^-1,   L[Hips] = L_can[Hips] R[Hips]^-1   (world)
// with R the canonical rig's T-pose reference (the skeleton message's `vrm.ref`). These are
// glTF-frame rotations (right-handed, a VRM 1.0 avatar faces +Z); VMC sends the same in Unity
// axes, q_unity = (x, -y, -z, w). A VRM 0.x avatar faces -Z in its own file: its normalised
// bones take the rotation turned half about Y, (-x, y, -z, w), and three-vrm's rotateVRM0 turns
// the whole model so both versions face +Z on screen.
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { VRMLoaderPlugin, VRMUtils } from '@pixiv/three-vrm';

// VRM humanoid bone names, in the canonical skeleton's joint order (UNITY_NAMES, lowerCamelCase)
export const VRM_BONES = ['hips', 'spine', 'chest', 'neck', 'head',
  'leftShoulder', 'leftUpperArm', 'leftLowerArm', 'leftHand',
  'rightShoulder', 'rightUpperArm', 'rightLowerArm', 'rightHand',
  'leftUpperLeg', 'leftLowerLeg', 'leftFoot', 'leftToes',
  'rightUpperLeg', 'rightLowerLeg', 'rightFoot', 'rightToes'];

// rot: flat J*4 (w, x, y, z) canonical local (joint 0 world); ref: flat J*4 (w, x, y, z)
// -> J THREE.Quaternion in the VRM 1.0 frame
export function canonicalToVrm(rot, parents, ref) {
  const J = parents.length;
  const R = [], out = [];
  for (let j = 0; j < J; j++) R.push(new THREE.Quaternion(ref[4 * j + 1], ref[4 * j + 2], ref[4 * j + 3], ref[4 * j]));
  for (let j = 0; j < J; j++) {
    const q = new THREE.Quaternion(rot[4 * j + 1], rot[4 * j + 2], rot[4 * j + 3], rot[4 * j]).normalize();
    const p = parents[j];
    const L = p < 0 ? q : R[p].clone().multiply(q);
    out.push(L.multiply(R[j].clone().invert()));
  }
  return out;
}

// bytes of a .vrm -> {vrm, version: '0' | '1'}; throws with a readable message otherwise
export async function parseVrm(buffer, name) {
  const loader = new GLTFLoader();
  loader.register((parser) => new VRMLoaderPlugin(parser));
  let gltf;
  try {
    gltf = await loader.parseAsync(buffer, '');
  } catch (e) {
    throw new Error(`${name}: not a glTF/VRM file (${e.message || e})`);
  }
  const vrm = gltf.userData.vrm;
  if (!vrm || !vrm.humanoid) throw new Error(`${name}: a glTF file without a VRM humanoid (no VRM / VRMC_vrm extension)`);
  VRMUtils.removeUnnecessaryVertices(gltf.scene);
  VRMUtils.rotateVRM0(vrm);
  vrm.scene.traverse((o) => { o.frustumCulled = false; });
  return { vrm, version: vrm.meta && vrm.meta.metaVersion === '0' ? '0' : '1' };
}

const GHOST_TINT = new THREE.Color(0x8fb8e8); // the input's copy: bluish, like the input skeleton

// one avatar on screen: a VRM in a group scaled to the scene's centimetres, at x (cm)
export class AvatarView {
  constructor(scene, x) {
    this.group = new THREE.Group();
    this.group.scale.setScalar(100); // VRM metres -> scene cm
    this.group.position.x = x;
    scene.add(this.group);
    this.vrm = null; this.version = null; this.name = null;
    this.applied = null; // {seq} of the last frame put on the bones
  }
  set(vrm, version, name, ghost = false) {
    this.clear();
    this.vrm = vrm; this.version = version; this.name = name;
    if (ghost) {
      vrm.scene.traverse((o) => {
        if (!o.isMesh) return;
        const mats = Array.isArray(o.material) ? o.material : [o.material];
        for (const m of mats) { m.transparent = true; m.opacity = 0.55; if (m.color) m.color.multiply(GHOST_TINT); }
      });
    }
    this.group.add(vrm.scene);
  }
  clear() {
    if (this.vrm) { this.group.remove(this.vrm.scene); VRMUtils.deepDispose(this.vrm.scene); }
    this.vrm = null; this.applied = null;
  }
  set visible(v) { this.group.visible = v; }
  // rot: flat J*4 canonical (w, x, y, z); root: Hips position (cm); rig: the skeleton's `vrm`
  update(skel, rot, root, inPlace, seq) {
    if (!this.vrm || !skel.vrm) return;
    const qs = canonicalToVrm(rot, skel.parents, skel.vrm.ref);
    const v0 = this.version === '0';
    const h = this.vrm.humanoid;
    for (let j = 0; j < VRM_BONES.length; j++) {
      const node = h.getNormalizedBoneNode(VRM_BONES[j]);
      if (!node) continue;
      const q = qs[j];
      if (v0) node.quaternion.set(-q.x, q.y, -q.z, q.w); else node.quaternion.copy(q);
    }
    const s = skel.vrm.hips_scale / 100;
    const p = [root[0] * s, root[1] * s, root[2] * s];
    if (inPlace) { p[0] = 0; p[2] = 0; }
    const hips = h.getNormalizedBoneNode('hips');
    if (hips) { if (v0) hips.position.set(-p[0], p[1], -p[2]); else hips.position.set(p[0], p[1], p[2]); }
    this.vrm.update(0); // normalised -> raw bones (and the skinned mesh)
    this.applied = { seq };
  }
  // for tests: bone rotations as set (normalised) and as the skinned skeleton holds them (raw)
  readBack() {
    if (!this.vrm) return null;
    const h = this.vrm.humanoid, norm = {}, raw = {};
    for (const b of VRM_BONES) {
      const n = h.getNormalizedBoneNode(b), r = h.getRawBoneNode(b);
      if (n) norm[b] = n.quaternion.toArray();
      if (r) raw[b] = r.quaternion.toArray();
    }
    const hips = h.getNormalizedBoneNode('hips');
    // the skinned bones' world positions in scene cm, as the stick views give theirs
    const world = {}, v = new THREE.Vector3();
    this.group.updateMatrixWorld(true);
    for (const b of VRM_BONES) { const r = h.getRawBoneNode(b); if (r) world[b] = r.getWorldPosition(v).toArray(); }
    return { version: this.version, name: this.name, seq: this.applied ? this.applied.seq : null,
      normalized: norm, raw, world, hips: hips ? hips.position.toArray() : null };
  }
}
