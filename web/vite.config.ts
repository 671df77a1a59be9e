// The dashboard is built into dist/, which the server embeds (server/src/assets.rs): the page
// is served at / and everything it loads from /assets/, with no CDN and no web fonts.
// `npx vite` serves the page with reloads; set ROADTRUTH_URL (e.g. http://127.0.0.1:8080) to
// send its API, tile and config requests to a running server.
import { defineConfig } from 'vite';

const server = process.env.ROADTRUTH_URL;

export default defineConfig({
  base: '/',
  build: {
    outDir: 'dist',
    assetsDir: 'assets',
    emptyOutDir: true,
    sourcemap: false,
    // MapLibre is most of the bundle (~1.1 MB minified, ~330 KB gzipped).
    chunkSizeWarningLimit: 1500,
  },
  server: server
    ? { proxy: { '/api': server, '/tiles': server, '/config.json': server } }
    : undefined,
});
