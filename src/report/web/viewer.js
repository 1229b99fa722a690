// The report's 3D viewers (src/report/report.hpp): three.js from the repository's node_modules,
// bundled with this file by esbuild into one classic script at build time (src/report/
// CMakeLists.txt), which `elevate3d report` writes beside each report as viewer.js.
//
// Why a classic script and base64 models: a page opened from file:// can load neither ES modules
// nor fetch() other files (Chromium gives file:// an opaque origin), but it can run <script src>
// files. Each model is a script models/NAME.js that sets window.E3D_MODELS[NAME] to the GLB's
// bytes in base64; GLTFLoader.parse() reads them from memory.
//
// Page contract (written by src/report/page.cpp):
//   <div class="viewer" data-model="NAME" data-label="...">  one per viewer; data-missing="why"
//                                                             where the model is not available
//   <div id="viewers" data-center="x,y,z" data-radius="r">  the frame every camera looks at (the
//                                                             reference model's bounding sphere)
// All viewers share one camera pose: orbiting, zooming or panning one moves the others.
// window.e3dReport exposes the viewers and a `ready` promise for tests and the console.

import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

function decodeBase64(text) {
  const binary = atob(text);
  const bytes = new Uint8Array(binary.length);
  for (let i = 0; i < binary.length; ++i) bytes[i] = binary.charCodeAt(i);
  return bytes.buffer;
}

function parseVector(text, fallback) {
  const v = (text || '').split(',').map(Number);
  return v.length === 3 && v.every(Number.isFinite) ? new THREE.Vector3(...v) : fallback;
}

// Materials as loaded (lit, the GLB's PBR values) or the base colour alone (unlit: the texture
// as the project's renderer shows it).
function setUnlit(root, unlit) {
  root.traverse((node) => {
    if (!node.isMesh) return;
    if (!node.userData.litMaterial) {
      const lit = node.material;
      node.userData.litMaterial = lit;
      node.userData.unlitMaterial = new THREE.MeshBasicMaterial({
        map: lit.map || null,
        color: lit.color ? lit.color.clone() : new THREE.Color(1, 1, 1),
        vertexColors: lit.vertexColors,
        side: THREE.DoubleSide,
        transparent: lit.transparent,
        opacity: lit.opacity,
      });
    }
    node.material = unlit ? node.userData.unlitMaterial : node.userData.litMaterial;
  });
}

class Viewer {
  constructor(element, frame) {
    this.element = element;
    this.name = element.dataset.model;
    this.loaded = false;
    this.canvas = document.createElement('canvas');
    element.prepend(this.canvas);
    this.renderer = new THREE.WebGLRenderer({
      canvas: this.canvas,
      antialias: true,
      preserveDrawingBuffer: true, // so that tests and screenshots can read the pixels
    });
    this.renderer.setPixelRatio(window.devicePixelRatio || 1);
    this.renderer.setClearColor(0xf4f4f4, 1);
    this.scene = new THREE.Scene();
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x808080, 2.0));
    const sun = new THREE.DirectionalLight(0xffffff, 1.5);
    sun.position.set(1, 2, 1.5);
    this.scene.add(sun);
    this.camera = new THREE.PerspectiveCamera(35, 1, frame.radius / 100, frame.radius * 100);
    this.camera.add(new THREE.DirectionalLight(0xffffff, 0.6)); // a head light
    this.scene.add(this.camera);
    this.controls = new OrbitControls(this.camera, this.canvas);
    this.controls.target.copy(frame.center);
    this.resize();
  }

  resize() {
    const w = Math.max(1, this.element.clientWidth);
    const h = Math.max(1, this.element.clientHeight);
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
  }

  load(base64) {
    return new Promise((resolve, reject) => {
      new GLTFLoader().parse(
        decodeBase64(base64),
        '',
        (gltf) => {
          this.model = gltf.scene;
          this.scene.add(gltf.scene);
          this.loaded = true;
          resolve(this);
        },
        (error) => reject(new Error(`${this.name}: ${error && error.message ? error.message : error}`)),
      );
    });
  }

  render() {
    this.renderer.render(this.scene, this.camera);
  }
}

function setUpViewers() {
  const container = document.getElementById('viewers');
  if (!container) return Promise.resolve([]);
  const frame = {
    center: parseVector(container.dataset.center, new THREE.Vector3()),
    radius: Number(container.dataset.radius) > 0 ? Number(container.dataset.radius) : 1,
  };
  const models = window.E3D_MODELS || {};
  const viewers = [];
  const loads = [];
  for (const element of container.querySelectorAll('.viewer')) {
    if (element.dataset.missing !== undefined) continue;
    const data = models[element.dataset.model];
    if (data === undefined) {
      element.dataset.missing = 'its model script did not load';
      element.querySelector('.status').textContent = 'model script missing';
      console.error(`report: no model data for viewer '${element.dataset.model}'`);
      continue;
    }
    const viewer = new Viewer(element, frame);
    viewers.push(viewer);
    loads.push(
      viewer.load(data).then(
        () => { element.querySelector('.status').textContent = ''; },
        (error) => {
          element.querySelector('.status').textContent = `cannot load: ${error.message}`;
          throw error;
        },
      ),
    );
  }

  // One pose for all: the camera starts looking from the front and a little above (the
  // project's yaw 0, pitch 20: from −Z towards +Z), at a distance that fits the frame.
  // The bounding sphere of the box is loose for most objects: 0.9 of its fitting distance.
  const distance = (0.9 * frame.radius) / Math.sin(THREE.MathUtils.degToRad(35 / 2));
  const pitch = THREE.MathUtils.degToRad(20);
  const start = new THREE.Vector3(0, Math.sin(pitch), -Math.cos(pitch)).multiplyScalar(distance);
  for (const v of viewers) {
    v.camera.position.copy(frame.center).add(start);
    v.controls.update();
  }
  let syncing = false;
  const renderAll = () => viewers.forEach((v) => v.loaded && v.render());
  for (const source of viewers) {
    source.controls.addEventListener('change', () => {
      if (syncing) return;
      syncing = true;
      for (const v of viewers) {
        if (v === source) continue;
        v.camera.position.copy(source.camera.position);
        v.camera.quaternion.copy(source.camera.quaternion);
        v.camera.zoom = source.camera.zoom;
        v.camera.updateProjectionMatrix();
        v.controls.target.copy(source.controls.target);
        v.controls.update();
      }
      syncing = false;
      renderAll();
    });
  }
  window.addEventListener('resize', () => {
    viewers.forEach((v) => v.resize());
    renderAll();
  });
  const unlit = document.getElementById('unlit');
  if (unlit) {
    unlit.addEventListener('change', () => {
      viewers.forEach((v) => v.model && setUnlit(v.model, unlit.checked));
      renderAll();
    });
  }
  const home = document.getElementById('home');
  if (home) {
    home.addEventListener('click', () => {
      for (const v of viewers) {
        v.camera.position.copy(frame.center).add(start);
        v.controls.target.copy(frame.center);
        v.controls.update();
      }
      renderAll();
    });
  }
  return Promise.all(loads).then(() => {
    renderAll();
    window.e3dReport.viewers = viewers;
    container.dataset.ready = String(viewers.length);
    return viewers;
  });
}

window.e3dReport = { viewers: [] };
window.e3dReport.ready = new Promise((resolve, reject) => {
  const start = () => setUpViewers().then(resolve, (error) => {
    console.error(`report: ${error.message}`);
    reject(error);
  });
  if (document.readyState === 'loading') {
    document.addEventListener('DOMContentLoaded', start);
  } else {
    start();
  }
});

