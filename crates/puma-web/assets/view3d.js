// The 3D view: the arm from its own URDF (the one `puma export urdf` writes), twice: the
// measured pose solid, the desired pose as a ghost; the flange frame's axes; the table and the
// targets of the scene. URDF is z-up; the view turns it into three.js's y-up.
// The libraries come as one bundle of only what this file uses (scripts/web-vendor-entry.js).
import * as THREE from './vendor/view3d-libs.min.js';

const { OrbitControls, URDFLoader } = THREE;

export const JOINTS = ['joint1', 'joint2', 'joint3', 'joint4', 'joint5', 'joint6'];

function ghostly(robot) {
  robot.traverse((o) => {
    if (o.isMesh) {
      o.material = o.material.clone();
      o.material.transparent = true;
      o.material.opacity = 0.28;
      o.material.depthWrite = false;
      o.material.color = new THREE.Color(0x42a5f5);
    }
  });
}

function tagTexture() {
  // A fiducial's look: black square, white border (the id is in the legend, not drawn).
  const c = document.createElement('canvas');
  c.width = c.height = 64;
  const g = c.getContext('2d');
  g.fillStyle = '#fff'; g.fillRect(0, 0, 64, 64);
  g.fillStyle = '#000'; g.fillRect(6, 6, 52, 52);
  g.fillStyle = '#fff'; g.fillRect(18, 18, 12, 12); g.fillRect(34, 30, 12, 12);
  return new THREE.CanvasTexture(c);
}

export class View3d {
  constructor(container, urdfText, sceneObjects) {
    this.container = container;
    this.renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(0xf7f7f5);
    const gl = this.renderer.getContext();
    const info = gl.getExtension('WEBGL_debug_renderer_info');
    this.rendererName = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
    container.appendChild(this.renderer.domElement);
    this.scene = new THREE.Scene();
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.02, 20);
    this.camera.position.set(2.1, 1.5, 1.9);
    this.controls = new OrbitControls(this.camera, this.renderer.domElement);
    this.controls.target.set(0.15, 0.55, 0);
    this.controls.update();
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x888888, 2.2));
    const sun = new THREE.DirectionalLight(0xffffff, 1.5);
    sun.position.set(2, 4, 3);
    this.scene.add(sun);
    const grid = new THREE.GridHelper(2, 20, 0xb0bec5, 0xcfd8dc);
    this.scene.add(grid);
    // Everything in the arm's base frame, z up.
    this.world = new THREE.Group();
    this.world.rotation.x = -Math.PI / 2;
    this.scene.add(this.world);
    const loader = new URDFLoader();
    this.robot = loader.parse(urdfText);
    // The ghost is a copy of the parsed robot (its own joints, its own materials below), not a
    // second parse: the page is ready sooner.
    this.ghost = this.robot.clone();
    ghostly(this.ghost);
    this.world.add(this.robot);
    this.world.add(this.ghost);
    const flange = this.robot.links['flange'];
    if (flange) flange.add(new THREE.AxesHelper(0.12));
    this.world.add(new THREE.AxesHelper(0.25));
    for (const o of sceneObjects) this.addObject(o);
    this.limits = JOINTS.map((name) => this.robot.joints[name].limit);
    new ResizeObserver(() => this.resize()).observe(container);
    this.resize();
    this.dirty = true;
    this.shown = null;
    // Each frame's time on the page's thread, kept for the benchmark.
    this.frameMs = [];
    this.onFirstPose = null;
    // At most 30 frames a second, and none while nothing moves: the view costs nothing with
    // the arm at rest.
    let last = 0;
    const loop = (now) => {
      if (this.dirty && now - last >= 33) {
        const started = performance.now();
        this.renderer.render(this.scene, this.camera);
        this.frameMs.push(performance.now() - started);
        if (this.frameMs.length === 1) performance.mark('puma-first-frame');
        // The first frame showing the arm's measured pose: the page is ready.
        if (this.shown && this.onFirstPose) { this.onFirstPose(performance.now()); this.onFirstPose = null; }
        if (this.frameMs.length > 3000) this.frameMs.shift();
        this.dirty = false;
        last = now;
      }
      requestAnimationFrame(loop);
    };
    this.controls.addEventListener('change', () => { this.dirty = true; });
    requestAnimationFrame(loop);
  }

  addObject(o) {
    if (o.kind === 'box') {
      const size = [0, 1, 2].map((i) => o.max_m[i] - o.min_m[i]);
      const mesh = new THREE.Mesh(
        new THREE.BoxGeometry(...size),
        new THREE.MeshStandardMaterial({ color: 0xbcaaa4, roughness: 0.9 }));
      mesh.position.set(...[0, 1, 2].map((i) => (o.max_m[i] + o.min_m[i]) / 2));
      mesh.name = o.name;
      this.world.add(mesh);
    } else if (o.kind === 'tag') {
      const mesh = new THREE.Mesh(
        new THREE.PlaneGeometry(o.size_m, o.size_m),
        new THREE.MeshBasicMaterial({ map: tagTexture(), side: THREE.DoubleSide }));
      mesh.position.set(...o.position_m);
      mesh.quaternion.set(...o.quaternion_xyzw);
      // Off the table's surface by a hair, so that it is not hidden in it.
      mesh.translateZ(0.001);
      mesh.name = `tag ${o.id}`;
      this.world.add(mesh);
    }
  }

  resize() {
    const w = this.container.clientWidth || 400;
    const h = this.container.clientHeight || 400;
    this.renderer.setSize(w, h);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  }

  show(qRad, qDesRad) {
    const same = this.shown && qRad.every((q, i) => Math.abs(q - this.shown[0][i]) < 1e-5 && Math.abs(qDesRad[i] - this.shown[1][i]) < 1e-5);
    if (same) return;
    this.shown = [qRad.slice(), qDesRad.slice()];
    JOINTS.forEach((name, i) => {
      this.robot.setJointValue(name, qRad[i]);
      this.ghost.setJointValue(name, qDesRad[i]);
    });
    this.dirty = true;
  }
}
