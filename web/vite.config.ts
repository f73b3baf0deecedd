import { defineConfig } from 'vite';

// The server serves dist/ at / with the API under /api on the same origin.
// `npm run dev` proxies /api to a server given by MAGLEV_LAB_URL (default http://127.0.0.1:8080).
const target = process.env.MAGLEV_LAB_URL ?? 'http://127.0.0.1:8080';

export default defineConfig({
  base: '/',
  build: { outDir: 'dist', emptyOutDir: true, sourcemap: false, target: 'es2022' },
  server: { proxy: { '/api': { target, ws: true, changeOrigin: false } } },
});
