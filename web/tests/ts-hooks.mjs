// Module hooks that let `node --test` import the dashboard's TypeScript sources (web/src) as
// they are: `.ts` files are transpiled with the project's own TypeScript (types dropped, no
// type check: `npm run check` does that) and extensionless relative imports (`./api`) resolve
// to `./api.ts`, as Vite resolves them. Registered by ts-register.mjs.
import { readFile } from 'node:fs/promises';
import ts from 'typescript';

export async function resolve(specifier, context, nextResolve) {
  try {
    return await nextResolve(specifier, context);
  } catch (err) {
    if (err?.code !== 'ERR_MODULE_NOT_FOUND' || !specifier.startsWith('.')) throw err;
    const [path, query] = specifier.split('?');
    return nextResolve(`${path}.ts${query ? `?${query}` : ''}`, context);
  }
}

export async function load(url, context, nextLoad) {
  if (!new URL(url).pathname.endsWith('.ts')) return nextLoad(url, context);
  const source = await readFile(new URL(url), 'utf8');
  const { outputText } = ts.transpileModule(source, {
    fileName: new URL(url).pathname,
    compilerOptions: { module: ts.ModuleKind.ESNext, target: ts.ScriptTarget.ES2022 },
  });
  return { format: 'module', source: outputText, shortCircuit: true };
}
