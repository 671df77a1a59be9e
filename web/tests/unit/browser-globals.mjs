// The few browser globals the dashboard's modules touch at import time or in the functions the
// unit tests call (Node has fetch, URL and Response already): in-memory storages and a
// location. Import it before importing a module of web/src.

/** A Storage kept in a Map, as localStorage and sessionStorage behave in one tab. */
export class MemoryStorage {
  #items = new Map();
  getItem(key) {
    return this.#items.has(key) ? this.#items.get(key) : null;
  }
  setItem(key, value) {
    this.#items.set(key, String(value));
  }
  removeItem(key) {
    this.#items.delete(key);
  }
  clear() {
    this.#items.clear();
  }
}

globalThis.localStorage ??= new MemoryStorage();
globalThis.sessionStorage ??= new MemoryStorage();
globalThis.location ??= new URL('http://127.0.0.1:8080/');
