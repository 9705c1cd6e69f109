// Loads the vendored classic scripts (player/vendor, copied from npm by tools/vendor.sh) once.

const loaded = new Map();

/** Resolve a path relative to the player's folder (this module sits in player/src). */
export function playerURL(path) {
  return new URL(`../${path}`, import.meta.url).href;
}

export function loadScript(path) {
  if (!loaded.has(path)) {
    loaded.set(path, new Promise((resolve, reject) => {
      const s = document.createElement('script');
      s.src = playerURL(path);
      s.onload = () => resolve();
      s.onerror = () => reject(new Error(`cannot load ${path}`));
      document.head.appendChild(s);
    }));
  }
  return loaded.get(path);
}
