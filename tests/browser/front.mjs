// A same-origin front for the real service while it does not serve web/ itself: static files from web/, every
// other request passed through unchanged to the service. scripts/test-browser.sh starts it only when the service
// answers GET / with something other than the dashboard.
//
//   node tests/browser/front.mjs --port 0 --backend http://127.0.0.1:8080   (prints the port it listens on)

import { createServer, request } from 'node:http';
import { readFile } from 'node:fs/promises';
import { extname, join, normalize } from 'node:path';
import { fileURLToPath } from 'node:url';

const WEB = fileURLToPath(new URL('../../web/', import.meta.url));
const TYPES = {
  '.html': 'text/html; charset=utf-8', '.js': 'text/javascript; charset=utf-8', '.css': 'text/css; charset=utf-8',
  '.svg': 'image/svg+xml', '.png': 'image/png', '.md': 'text/markdown; charset=utf-8', '.ts': 'text/plain; charset=utf-8',
};
const API = /^\/(experiments|healthz|readyz|openapi\.json|docs|api-docs|swagger)(\/|$|\?)/;

export function createFront(backend) {
  const b = new URL(backend);
  return createServer(async (req, res) => {
    const url = new URL(req.url, 'http://front');
    if (API.test(url.pathname)) {
      const up = request({ host: b.hostname, port: b.port, path: req.url, method: req.method, headers: { ...req.headers, host: b.host } }, (r) => {
        res.writeHead(r.statusCode, r.headers);
        r.pipe(res);
      });
      up.on('error', (err) => { res.writeHead(502, { 'content-type': 'text/plain' }); res.end(String(err)); });
      req.pipe(up);
      return;
    }
    const path = normalize(join(WEB, url.pathname === '/' ? 'index.html' : decodeURIComponent(url.pathname)));
    if (!path.startsWith(WEB)) { res.writeHead(404); res.end(); return; }
    try {
      const data = await readFile(path);
      res.writeHead(200, { 'content-type': TYPES[extname(path)] ?? 'application/octet-stream' });
      res.end(data);
    } catch {
      res.writeHead(404, { 'content-type': 'text/plain' });
      res.end('not found');
    }
  });
}

if (process.argv[1] === fileURLToPath(import.meta.url)) {
  const arg = (name, def) => { const i = process.argv.indexOf(name); return i > 0 ? process.argv[i + 1] : def; };
  const server = createFront(arg('--backend', 'http://127.0.0.1:8080'));
  server.listen(Number(arg('--port', '0')), '127.0.0.1', () => console.log(server.address().port));
  for (const sig of ['SIGINT', 'SIGTERM']) process.on(sig, () => server.close(() => process.exit(0)));
}
