// Loads the vendored libraries (player/vendor, copied from npm by tools/vendor.sh) once: in a page
// as classic scripts (each defines a global), in node (the golden replay, tools/) as CommonJS code
// run with a `module` of its own, so the same decoder modules run in both.

const loaded = new Map();
const IN_PAGE = typeof document !== 'undefined';

/** Resolve a path relative to the player's folder (this module sits in player/src). */
export function playerURL(path) {
  return new URL(`../${path}`, import.meta.url).href;
}

/** Bytes of a vendored file (the Draco WebAssembly): fetched in a page, read from disk in node. */
export async function vendorBytes(path) {
  if (IN_PAGE) return (await fetch(playerURL(path))).arrayBuffer();
  const { readFile } = await import('node:fs/promises');
  return readFile(new URL(playerURL(path)));
}

async function nodeScript(path, name) {
  const [{ readFile }, vm, { createRequire }, { fileURLToPath }] = await Promise.all([
    import('node:fs/promises'), import('node:vm'), import('node:module'), import('node:url')]);
  const file = fileURLToPath(playerURL(path));
  const code = await readFile(file, 'utf8');
  const module = { exports: {} };
  const wrapped = vm.runInThisContext(`(function (exports, require, module, __filename, __dirname) {${code}\n})`, { filename: file });
  wrapped(module.exports, createRequire(file), module, file, file.replace(/\/[^/]*$/, ''));
  const out = module.exports[name] || module.exports;
  if (typeof out !== 'function' && typeof out !== 'object') throw new Error(`${path} did not define ${name}`);
  return out;
}

/** The global `name` that the vendored script at `path` defines (loaded once). */
export function loadScript(path, name) {
  if (!loaded.has(path)) {
    loaded.set(path, IN_PAGE ? new Promise((resolve, reject) => {
      const s = document.createElement('script');
      s.src = playerURL(path);
      s.onload = () => (globalThis[name] ? resolve(globalThis[name]) : reject(new Error(`${path} did not define ${name}`)));
      s.onerror = () => reject(new Error(`cannot load ${path}`));
      document.head.appendChild(s);
    }) : nodeScript(path, name));
  }
  return loaded.get(path);
}
