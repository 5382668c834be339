// Render a .glb with three.js (npm `three`) in headless Chromium (Debian's
// `chromium-headless-shell`, driven by npm `puppeteer-core`), as a user's viewer would:
// a 90° pinhole camera at the origin looking along each of the six axes, with an
// ambient and a directional light in the scene (an unlit material ignores them), the
// background pure magenta so that any hole or crack is visible.
//
// Usage: node render_glb_three.mjs ROOM.glb OUT_DIR [SIZE] [VIEWS.json]
//   writes OUT_DIR/view_<name>.png (SIZE×SIZE, default 128) for
//   name in px, nx, py, ny, pz, nz, and prints the views as JSON:
//   [{"name", "dir": [x,y,z], "up": [x,y,z], "file"}].
//   VIEWS.json replaces the six views: [{"name", "eye": [x,y,z], "dir", "up", "fov",
//   "clipAbove": y or null}] (clipAbove cuts away everything above height y, to look
//   into the room from above).
// The browser: $CHROMIUM, else chromium-headless-shell, chromium or chromium-browser.
import fs from "node:fs";
import http from "node:http";
import path from "node:path";
import { execFileSync } from "node:child_process";
import { createRequire } from "node:module";
import puppeteer from "puppeteer-core";

const [glbPath, outDir, sizeArg] = process.argv.slice(2);
if (!glbPath || !outDir) {
  process.stderr.write("usage: node render_glb_three.mjs ROOM.glb OUT_DIR [SIZE]\n");
  process.exit(2);
}
const size = Number(sizeArg || 128);
const viewsArg = process.argv[5];
const require = createRequire(import.meta.url);
const threeRoot = path.resolve(path.dirname(require.resolve("three")), "..");  // build/..

let VIEWS = [
  { name: "pz", dir: [0, 0, 1], up: [0, 1, 0] },
  { name: "nz", dir: [0, 0, -1], up: [0, 1, 0] },
  { name: "px", dir: [1, 0, 0], up: [0, 1, 0] },
  { name: "nx", dir: [-1, 0, 0], up: [0, 1, 0] },
  { name: "py", dir: [0, 1, 0], up: [0, 0, -1] },
  { name: "ny", dir: [0, -1, 0], up: [0, 0, 1] },
];

function findBrowser() {
  const names = [process.env.CHROMIUM, "chromium-headless-shell", "chromium",
                 "chromium-browser"].filter(Boolean);
  for (const n of names) {
    if (n.includes("/") && fs.existsSync(n)) return n;
    try {
      return execFileSync("which", [n], { encoding: "utf8" }).trim();
    } catch (e) { /* next */ }
  }
  throw new Error("no Chromium found (apt install chromium-headless-shell, or set $CHROMIUM)");
}

const PAGE = `<!doctype html><html><body style="margin:0">
<script type="importmap">{"imports": {"three": "/three/build/three.module.js",
  "three/addons/": "/three/examples/jsm/"}}</script>
<script type="module">
import * as THREE from "three";
import { GLTFLoader } from "three/addons/loaders/GLTFLoader.js";
window.renderViews = async (views, size) => {
  const renderer = new THREE.WebGLRenderer({ antialias: false, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  renderer.setSize(size, size);
  document.body.appendChild(renderer.domElement);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(1, 0, 1);
  scene.add(new THREE.AmbientLight(0xffffff, 0.3));
  const sun = new THREE.DirectionalLight(0xffffff, 2.0);
  sun.position.set(1, 2, 3);
  scene.add(sun);
  const gltf = await new GLTFLoader().loadAsync("/room.glb");
  scene.add(gltf.scene);
  const camera = new THREE.PerspectiveCamera(90, 1, 0.01, 1000);
  const out = [];
  for (const v of views) {
    const eye = v.eye || [0, 0, 0];
    camera.fov = v.fov || 90;
    camera.updateProjectionMatrix();
    camera.position.set(...eye);
    camera.up.set(...v.up);
    camera.lookAt(eye[0] + v.dir[0], eye[1] + v.dir[1], eye[2] + v.dir[2]);
    renderer.clippingPlanes = v.clipAbove == null ? [] :
      [new THREE.Plane(new THREE.Vector3(0, -1, 0), v.clipAbove)];
    renderer.render(scene, camera);
    out.push(renderer.domElement.toDataURL("image/png"));
  }
  return out;
};
window.ready = true;
</script></body></html>`;

const server = http.createServer((req, res) => {
  const url = decodeURIComponent(req.url.split("?")[0]);
  let file = null, type = "application/octet-stream";
  if (url === "/") { res.writeHead(200, { "Content-Type": "text/html" }); res.end(PAGE); return; }
  if (url === "/room.glb") file = glbPath;
  else if (url.startsWith("/three/")) {
    file = path.join(threeRoot, path.normalize(url.slice("/three/".length)));
    if (!file.startsWith(threeRoot)) file = null;
    type = "text/javascript";
  }
  if (!file || !fs.existsSync(file)) { res.writeHead(404); res.end(); return; }
  res.writeHead(200, { "Content-Type": type });
  fs.createReadStream(file).pipe(res);
});

if (viewsArg) VIEWS = JSON.parse(fs.readFileSync(viewsArg, "utf8"));
let browser;
try {
  await new Promise((ok) => server.listen(0, "127.0.0.1", ok));
  browser = await puppeteer.launch({
    executablePath: findBrowser(), headless: "shell",
    args: ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
           "--ignore-gpu-blocklist"],
  });
  const page = await browser.newPage();
  const errors = [];
  page.on("pageerror", (e) => errors.push(String(e)));
  page.on("console", (m) => { if (m.type() === "error") errors.push(m.text()); });
  await page.goto(`http://127.0.0.1:${server.address().port}/`);
  await page.waitForFunction("window.ready === true", { timeout: 30000 });
  const urls = await page.evaluate((v, s) => window.renderViews(v, s), VIEWS, size);
  if (errors.length) throw new Error(errors.join("; "));
  fs.mkdirSync(outDir, { recursive: true });
  const result = VIEWS.map((v, k) => {
    const file = path.join(outDir, `view_${v.name}.png`);
    fs.writeFileSync(file, Buffer.from(urls[k].split(",")[1], "base64"));
    return { ...v, file };
  });
  process.stdout.write(JSON.stringify(result) + "\n");
} catch (e) {
  process.stderr.write(String(e && e.message || e).split("\n")[0] + "\n");
  process.exitCode = 3;
} finally {
  if (browser) await browser.close();
  server.close();
}
