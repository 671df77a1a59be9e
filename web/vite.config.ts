// The dashboard is built into dist/, which the server embeds (server/src/assets.rs): the page
// is served at / and everything it loads from /assets/, with no CDN and no web fonts.
import { defineConfig } from 'vite';

export default defineConfig({
  base: '/',
  build: {
    outDir: 'dist',
    assetsDir: 'assets',
    emptyOutDir: true,
    sourcemap: false,
    // MapLibre alone is ~1 MB unminified source; its minified bundle is the bulk of the page.
    chunkSizeWarningLimit: 1500,
  },
});
