// probeopt viewer: a mesh lit by a probe through PRT, beside three.js's own SH-9 lighting.
// It reads the files `probeopt view` wrote as they are: viewer.json (camera, albedo,
// exposure), transport.glb (per-vertex transport, attributes _probe_t0.. once loaded),
// probe/tables.json + probe/prt_shading.glsl (the export's tables and GLSL) and lighting.json
// (probeopt.lighting/1: the cells' radiance, the sun, three.js's LightProbe + DirectionalLight).
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

// What the page tells a test (tests/test_view.py polls window.probeoptViewer): whether the
// first frame is drawn, and every error (WebGL, shader, network, script).
const report = { ready: false, errors: [] };
window.probeoptViewer = report;
const statusLine = document.getElementById('status');
function fail(what) {
  report.errors.push(String(what));
  statusLine.textContent = `error: ${report.errors[0]}`;
  statusLine.className = 'error';
}
window.addEventListener('error', (e) => fail(e.message));
window.addEventListener('unhandledrejection', (e) => fail(e.reason));
const consoleError = console.error.bind(console);
console.error = (...args) => { fail(args.join(' ')); consoleError(...args); };

const test = new URLSearchParams(location.search).has('test');
if (test) document.body.classList.add('test');

async function fetchOk(url) {
  const response = await fetch(url);
  if (!response.ok) throw new Error(`${url}: HTTP ${response.status}`);
  return response;
}

// probeopt.render's tone map, sRGB(ACES(k L)) with Narkowicz's fit at 0.6 k L, as three.js's
// CustomToneMapping; three.js then encodes sRGB (outputColorSpace).
const customToneMapping = 'vec3 CustomToneMapping( vec3 color ) { return color; }';
if (!THREE.ShaderChunk.tonemapping_pars_fragment.includes(customToneMapping)) {
  fail('three.js has no CustomToneMapping hook to replace');
}
THREE.ShaderChunk.tonemapping_pars_fragment = THREE.ShaderChunk.tonemapping_pars_fragment.replace(
  customToneMapping,
  `vec3 CustomToneMapping( vec3 color ) {
    vec3 x = 0.6 * toneMappingExposure * max( color, 0.0 );
    return clamp( x * ( 2.51 * x + 0.03 ) / ( x * ( 2.43 * x + 0.59 ) + 0.14 ), 0.0, 1.0 );
  }`,
);

function renderer(canvas, width, height, exposure) {
  const r = new THREE.WebGLRenderer({ canvas, antialias: !test, preserveDrawingBuffer: test });
  r.setPixelRatio(1);
  r.setSize(width, height);
  r.outputColorSpace = THREE.SRGBColorSpace;
  r.toneMapping = THREE.CustomToneMapping;
  r.toneMappingExposure = exposure;
  r.shadowMap.enabled = true;
  r.shadowMap.type = THREE.PCFSoftShadowMap;
  r.debug.onShaderError = (gl, program, vs, fs) => fail(
    `shader: ${gl.getProgramInfoLog(program)} ${gl.getShaderInfoLog(vs)} ${gl.getShaderInfoLog(fs)}`);
  canvas.addEventListener('webglcontextlost', () => fail(`WebGL context lost (${canvas.id})`));
  return r;
}

function grey(value) { return new THREE.Color().setRGB(value, value, value, THREE.LinearSRGBColorSpace); }
function gl([x, y, z]) { return new THREE.Vector3(x, z, -y); }  // ENU -> y-up (enu_to_gl)

function patch(source, marker, addition) {
  if (!source.includes(marker)) fail(`three.js shader has no ${marker}`);
  return source.replace(marker, `${marker}\n${addition}`);
}

// The PRT material: three.js's Lambert (its DirectionalLight and shadow map give the sun term
// ρ/π Ê (n·s)⁺ V, probeoptSun's formula) plus the sky ρ Σ T_m c_m from the exported GLSL.
function prtMaterial(glsl, coefficients, albedo) {
  const material = new THREE.MeshLambertMaterial({ color: grey(albedo) });
  material.onBeforeCompile = (shader) => {
    shader.uniforms.u_probeCoefficients = { value: coefficients };
    shader.vertexShader = patch(shader.vertexShader, '#include <common>',
      `${glsl}\nout vec3 vProbeSky;`);
    shader.vertexShader = patch(shader.vertexShader, '#include <begin_vertex>',
      'vProbeSky = probeoptRadiance( vec3( 1.0 ) );');
    shader.fragmentShader = patch(shader.fragmentShader, '#include <common>', 'in vec3 vProbeSky;');
    shader.fragmentShader = patch(shader.fragmentShader, '#include <lights_fragment_end>',
      'reflectedLight.indirectDiffuse += diffuseColor.rgb * vProbeSky;');
  };
  return material;
}

function sunLight(entry, bounds) {
  const light = new THREE.DirectionalLight(new THREE.Color().setRGB(...entry.color, THREE.LinearSRGBColorSpace), entry.intensity);
  const r = bounds.radius;
  light.castShadow = true;
  light.shadow.mapSize.set(2048, 2048);
  Object.assign(light.shadow.camera, { left: -r, right: r, top: r, bottom: -r, near: 0.01 * r, far: 4 * r });
  light.shadow.bias = -0.0005;
  light.shadow.normalBias = 0.01 * r;
  light.target.position.fromArray(bounds.centre);
  return light;
}

function aimSun(light, direction, bounds) {
  light.position.copy(direction).normalize().multiplyScalar(2 * bounds.radius).add(light.target.position);
  light.visible = direction.y > 0;
}

// The partition on a sphere: each face coloured by the coefficient of its cell (the nearest
// cell direction: the cells are spherical Voronoi cells), the cell borders, the sun path.
function partitionScene(tables, coefficients, sunPath) {
  const scene = new THREE.Scene();
  const directions = tables.cells.map((c) => gl(c.direction));
  const geometry = new THREE.IcosahedronGeometry(1, 32);
  const p = geometry.attributes.position;
  const colours = new Float32Array(p.count * 3);
  const a = new THREE.Vector3(), b = new THREE.Vector3(), c = new THREE.Vector3();
  for (let f = 0; f < p.count; f += 3) {
    a.fromBufferAttribute(p, f).add(b.fromBufferAttribute(p, f + 1)).add(c.fromBufferAttribute(p, f + 2));
    let best = 0;
    directions.forEach((d, i) => { if (d.dot(a) > directions[best].dot(a)) best = i; });
    for (let v = 0; v < 3; v++) colours.set(coefficients[best].toArray(), 3 * (f + v));
  }
  geometry.setAttribute('color', new THREE.BufferAttribute(colours, 3));
  scene.add(new THREE.Mesh(geometry, new THREE.MeshBasicMaterial({ vertexColors: true })));
  const border = new THREE.LineBasicMaterial({ color: 0xffffff, toneMapped: false });
  for (const cell of tables.cells) {
    const corners = cell.polygon.map((v) => gl(v).normalize());
    const points = [];
    corners.forEach((v, i) => {
      const w = corners[(i + 1) % corners.length];
      for (let t = 0; t <= 16; t++) points.push(v.clone().lerp(w, t / 16).normalize().multiplyScalar(1.003));
    });
    scene.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints(points), border));
  }
  if (sunPath) {
    const points = sunPath.map((s) => gl(s.direction).multiplyScalar(1.01));
    const path = new THREE.LineBasicMaterial({ color: 0xffa020, toneMapped: false });
    scene.add(new THREE.Line(new THREE.BufferGeometry().setFromPoints(points), path));
  }
  const marker = new THREE.Mesh(new THREE.SphereGeometry(0.04),
    new THREE.MeshBasicMaterial({ color: 0xffee00, toneMapped: false }));
  marker.visible = false;
  scene.add(marker);
  return { scene, marker };
}

function readingsTable(tables, lighting, coefficients, exposure) {
  const body = document.querySelector('#readings tbody');
  lighting.cells.forEach((cell, i) => {
    const row = body.insertRow();
    const swatch = coefficients[i].clone().multiplyScalar(exposure);
    const css = new THREE.Color().setRGB(...swatch.toArray().map((v) => Math.min(v, 1)),
      THREE.LinearSRGBColorSpace).getStyle();
    const rgb = cell.radiance ? cell.radiance.map((v) => v.toPrecision(3)).join(', ') : 'unknown';
    row.insertCell().textContent = cell.estimated ? `${i}*` : `${i}`;
    const s = row.insertCell(); s.className = 'swatch'; s.style.background = css;
    row.insertCell().textContent = rgb;
    row.insertCell().textContent = tables.cells[i].solid_angle_sr.toFixed(3);
  });
}

async function main() {
  const config = await (await fetchOk('viewer.json')).json();
  const [tables, lighting, glsl, gltf] = await Promise.all([
    fetchOk(config.tables).then((r) => r.json()),
    fetchOk(config.lighting).then((r) => r.json()),
    fetchOk(config.glsl).then((r) => r.text()),
    new GLTFLoader().loadAsync(config.mesh),
  ]);
  document.getElementById('title').textContent = `${config.design.name} (k = ${config.design.k}), ` +
    `lighting: ${lighting.reconstruction.name} reconstruction`;
  let mesh = null;
  gltf.scene.traverse((o) => { if (o.isMesh) mesh = o; });
  const names = tables.shaders.attributes.threejs;
  for (const name of names) {
    if (!mesh.geometry.attributes[name]) fail(`transport.glb has no attribute ${name} (three.js name)`);
  }
  // u_probeCoefficients[4q]: the cells' radiance ĉ_i, zero past m and where unknown.
  const coefficients = Array.from({ length: 4 * names.length }, (_, i) =>
    new THREE.Vector3(...((lighting.cells[i] && lighting.cells[i].radiance) || [0, 0, 0])));

  const { camera: c, bounds, albedo, exposure } = config;
  const distance = new THREE.Vector3().fromArray(c.position).distanceTo(new THREE.Vector3().fromArray(c.target));
  const camera = new THREE.PerspectiveCamera(c.fov_deg, c.width / c.height, 0.01 * distance, 100 * distance);
  camera.position.fromArray(c.position);
  camera.up.fromArray(c.up);
  camera.lookAt(new THREE.Vector3().fromArray(c.target));

  const three = lighting.engines.threejs;
  const prtScene = new THREE.Scene();
  const shScene = new THREE.Scene();
  mesh.material = prtMaterial(glsl, coefficients, albedo);
  const shMesh = new THREE.Mesh(mesh.geometry, new THREE.MeshLambertMaterial({ color: grey(albedo) }));
  for (const [scene, m] of [[prtScene, mesh], [shScene, shMesh]]) {
    m.castShadow = m.receiveShadow = true;
    scene.add(m);
  }
  shScene.add(new THREE.LightProbe(new THREE.SphericalHarmonics3().fromArray(three.light_probe_sh.flat()), 1));
  const suns = [];
  if (three.directional_light) {
    for (const scene of [prtScene, shScene]) {
      const light = sunLight(three.directional_light, bounds);
      aimSun(light, new THREE.Vector3().fromArray(three.directional_light.position), bounds);
      scene.add(light, light.target);
      suns.push(light);
    }
    document.getElementById('sun-note').textContent = ' + the sun and its shadow map';
  }

  const prtRenderer = renderer(document.getElementById('prt'), c.width, c.height, exposure);
  const shRenderer = renderer(document.getElementById('sh'), c.width, c.height, exposure);
  const sphereCanvas = document.getElementById('sphere');
  const sphereRenderer = renderer(sphereCanvas, 320, 320, exposure * albedo);
  const sphereCamera = new THREE.PerspectiveCamera(35, 1, 0.1, 20);
  sphereCamera.position.set(2.4, 2.0, 2.4);
  sphereCamera.lookAt(0, 0, 0);
  const partition = partitionScene(tables, coefficients, config.sun_path);
  readingsTable(tables, lighting, coefficients, exposure * albedo);

  const views = [[prtRenderer, prtScene, camera], [shRenderer, shScene, camera],
    [sphereRenderer, partition.scene, sphereCamera]];
  function draw() {
    for (const [r, scene, cam] of views) {
      r.render(scene, cam);
      const error = r.getContext().getError();
      if (error !== 0) fail(`WebGL error 0x${error.toString(16)} (${r.domElement.id})`);
    }
  }

  const truth = document.getElementById('truth');
  if (config.ground_truth) truth.src = config.ground_truth;
  else {
    truth.hidden = true;
    document.getElementById('truth-caption').textContent =
      'no ground truth: the true environment is not known (give --env or --prior)';
  }
  document.getElementById('reference').src = config.reference_prt;

  // The sun-path slider (sun-path designs with a sun term): the sun moves along the design's
  // path with its irradiance kept; the sky's coefficients stay those of the lighting.
  if (config.sun_path && suns.length) {
    const slider = document.getElementById('slider');
    const label = document.getElementById('time-label');
    const path = config.sun_path;
    const s0 = gl(lighting.sun.direction);
    let start = 0;
    path.forEach((p, i) => { if (gl(p.direction).dot(s0) > gl(path[start].direction).dot(s0)) start = i; });
    slider.max = String(path.length - 1);
    slider.value = String(start);
    const move = () => {
      const p = path[Number(slider.value)];
      for (const light of suns) aimSun(light, gl(p.direction), bounds);
      partition.marker.position.copy(gl(p.direction).multiplyScalar(1.05));
      label.textContent = `${p.time} UTC, elevation ${p.elevation_deg.toFixed(1)}°`;
      draw();
    };
    slider.addEventListener('input', move);
    document.getElementById('time').hidden = false;
    // Until the slider moves, the sun is the lighting's own (the path's nearest step marked).
    const sun = lighting.sun;
    label.textContent = `the lighting's sun: azimuth ${sun.azimuth_deg.toFixed(1)}°, ` +
      `elevation ${sun.elevation_deg.toFixed(1)}° (nearest step ${path[start].time} UTC)`;
    partition.marker.position.copy(s0.clone().multiplyScalar(1.05));
    partition.marker.visible = true;
  } else if (lighting.sun && lighting.sun.detected) {
    partition.marker.position.copy(gl(lighting.sun.direction).multiplyScalar(1.05));
    partition.marker.visible = true;
  }

  if (!test) {
    for (const canvas of [prtRenderer.domElement, shRenderer.domElement]) {
      new OrbitControls(camera, canvas).addEventListener('change', draw);
    }
    new OrbitControls(sphereCamera, sphereCanvas).addEventListener('change', draw);
  }
  draw();
  await new Promise((resolve) => requestAnimationFrame(() => requestAnimationFrame(resolve)));
  if (!report.errors.length) statusLine.textContent = 'ready';
  report.ready = true;
}

main().catch((error) => { fail(error && error.stack ? error.stack : error); report.ready = true; });
