// Builds the platform web app into the Python package (src/heritage_nerf/server/static), which
// hnerf serve serves at /, so that pip users need no Node. File names carry no hash: the built
// files are committed and diff cleanly. build-info.json records a hash of the sources (the app's
// and the viewer core's in ../src, which the app embeds) so tests/app/test_app_build.py can tell a
// stale build.
import { createHash } from 'node:crypto';
import { readFileSync, readdirSync, statSync } from 'node:fs';
import { join, relative, sep } from 'node:path';
import { fileURLToPath } from 'node:url';
import { defineConfig } from 'vite';

const root = fileURLToPath(new URL('.', import.meta.url));
const outDir = join(root, '..', '..', 'src', 'heritage_nerf', 'server', 'static');

// The inputs of the build, as tests/app/test_app_build.py lists them too.
const TOP = ['index.html', 'package.json', 'package-lock.json', 'tsconfig.json', 'vite.config.mjs'];

function walk(dir) {
  return readdirSync(dir).flatMap((name) => {
    const p = join(dir, name);
    return statSync(p).isDirectory() ? walk(p) : [p];
  });
}

/** sha256 over sorted (path relative to web/app, POSIX, NUL, bytes, NUL) of every input. */
export function sourceHash() {
  const files = [...TOP.map((f) => join(root, f)), ...walk(join(root, 'src')), ...walk(join(root, '..', 'src'))]
    .map((p) => relative(root, p).split(sep).join('/'))
    .sort();
  const h = createHash('sha256');
  for (const f of files) {
    h.update(f);
    h.update('\0');
    h.update(readFileSync(join(root, f)));
    h.update('\0');
  }
  return { sha256: h.digest('hex'), files };
}

function buildStamp() {
  return {
    name: 'heritage-build-stamp',
    generateBundle() {
      const pkg = JSON.parse(readFileSync(join(root, 'package.json'), 'utf8'));
      const { sha256, files } = sourceHash();
      this.emitFile({
        type: 'asset',
        fileName: 'build-info.json',
        source: JSON.stringify({ source_sha256: sha256, files, dependencies: pkg.dependencies }, null, 2) + '\n',
      });
    },
  };
}

export default defineConfig({
  root,
  base: '/',
  plugins: [buildStamp()],
  // the viewer core (../src) imports three too: one copy, this package's
  resolve: { dedupe: ['three'] },
  build: {
    outDir,
    emptyOutDir: true,
    assetsDir: 'assets',
    sourcemap: false,
    target: 'es2022',
    reportCompressedSize: false,
    chunkSizeWarningLimit: 1200,
    rollupOptions: {
      output: {
        entryFileNames: 'assets/app.js',
        chunkFileNames: 'assets/[name].js',
        assetFileNames: 'assets/[name][extname]',
      },
    },
  },
});
