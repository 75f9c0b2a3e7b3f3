// Checks docs/openapi.yaml against the server, both ways:
//  - every route in api/server.c's route table is a path of the spec, with the
//    same methods (the table's Allow string); a route ending in / is a prefix:
//    the spec's paths under it ({id} ones) have its methods together;
//  - every path of the spec is answered by the running daemon at BASE: its
//    OPTIONS answer is not 404 and its Allow header lists exactly the spec's
//    methods (plus HEAD with GET, and OPTIONS).
// Path parameters ({file}) take the `example` of their parameter in the spec.
// Usage: node tests/api/routes.mjs BASE api/server.c docs/openapi.yaml
// Prints one line per problem and "N routes checked"; exit 1 on any problem.
import fs from 'node:fs';
import { createRequire } from 'node:module';
const require = createRequire(import.meta.url);
const yaml = require('js-yaml');

const [base, serverC, specPath] = process.argv.slice(2);
const spec = yaml.load(fs.readFileSync(specPath, 'utf8'));
const VERBS = ['get', 'put', 'post', 'delete', 'patch'];
const problems = [];

const norm = (list) => [...new Set(list.map((m) => m.trim().toUpperCase()).filter(Boolean))].sort().join(', ');
const specMethods = (item) => {
    const m = VERBS.filter((v) => item[v]).map((v) => v.toUpperCase());
    if (m.includes('GET')) m.push('HEAD');
    m.push('OPTIONS');
    return norm(m);
};

// the route table: {"/path", M_..., "ALLOW", ...}
const src = fs.readFileSync(serverC, 'utf8');
const table = src.slice(src.indexOf('routes[] = {'), src.indexOf('};', src.indexOf('routes[] = {')));
const allowGet = (src.match(/#define ALLOW_GET "([^"]*)"/) || [])[1];
const rows = [...table.matchAll(/\{\s*"([^"]+)",\s*[^,]+,\s*(ALLOW_GET|"[^"]*")/g)].map((m) => ({
    path: m[1],
    allow: norm((m[2] === 'ALLOW_GET' ? allowGet : m[2].slice(1, -1)).split(',')),
}));
if (rows.length < 5) problems.push(`${serverC}: found only ${rows.length} routes in the route table: is the parser out of date?`);

// a spec path as a pattern ({x} matches one segment) and as a URL to try
const pattern = (p) => new RegExp('^' + p.replace(/[.*+?^$()|[\]\\]/g, '\\$&').replace(/\\?\{[^}]+\\?\}/g, '[^/]+').replace(/\{[^}]+\}/g, '[^/]+') + '$');
const concrete = (p, item) => p.replace(/\{([^}]+)\}/g, (_, name) => {
    const params = [...(item.parameters || []), ...VERBS.flatMap((v) => (item[v] && item[v].parameters) || [])];
    const prm = params.find((x) => x.name === name && x.in === 'path');
    if (!prm || (prm.example === undefined && (!prm.schema || prm.schema.example === undefined))) {
        problems.push(`${specPath}: ${p}: path parameter {${name}} has no example to try it with`);
        return 'x';
    }
    return encodeURIComponent(String(prm.example !== undefined ? prm.example : prm.schema.example));
});

const paths = spec.paths || {};
for (const r of rows) {
    if (r.path.endsWith('/')) { // a prefix route: the spec's paths under it, their methods together
        const under = Object.keys(paths).filter((p) => p.startsWith(r.path) && !rows.some((x) => x.path === p));
        if (!under.length) { problems.push(`prefix route ${r.path} (${r.allow}) has no path under it in ${specPath}`); continue; }
        const want = norm(under.flatMap((p) => specMethods(paths[p]).split(', ')));
        if (want !== r.allow) problems.push(`prefix route ${r.path}: the server allows ${r.allow}, ${specPath}'s paths under it have ${want}`);
        continue;
    }
    const hit = Object.keys(paths).find((p) => p === r.path) || Object.keys(paths).find((p) => pattern(p).test(r.path));
    if (!hit) { problems.push(`route ${r.path} (${r.allow}) is not in ${specPath}`); continue; }
    const want = specMethods(paths[hit]);
    if (want !== r.allow) problems.push(`route ${r.path}: the server allows ${r.allow}, ${specPath} says ${want}`);
}

let checked = 0;
for (const [p, item] of Object.entries(paths)) {
    const url = base + concrete(p, item);
    const res = await fetch(url, { method: 'OPTIONS', signal: AbortSignal.timeout(5000) });
    await res.arrayBuffer();
    checked++;
    if (res.status === 404) { problems.push(`${specPath}: ${p}: the server answers 404 (${url})`); continue; }
    const allow = norm((res.headers.get('allow') || '').split(','));
    const want = specMethods(item);
    if (allow !== want) problems.push(`${specPath}: ${p}: the server's Allow is "${allow}", the spec has ${want} (${url})`);
}
for (const p of problems) console.log('FAIL: ' + p);
console.log(`${rows.length} routes in the table, ${checked} spec paths tried, ${problems.length} problems`);
process.exit(problems.length ? 1 : 0);
