// The dashboard's API client (web/src/api.ts): paging through `{items, next}` lists, the token
// on every call, and the server's problem+json errors.
import { test, beforeEach } from 'node:test';
import assert from 'node:assert/strict';
import './browser-globals.mjs';

const api = await import('../../src/api.ts');
const session = await import('../../src/session.ts');

/** Replaces fetch with `answer(url, init)`, recording every call. */
function serve(answer) {
  const calls = [];
  globalThis.fetch = async (url, init = {}) => {
    calls.push({ url, headers: init.headers ?? {} });
    return answer(url, init);
  };
  return calls;
}

const json = (body, status = 200) =>
  new Response(JSON.stringify(body), { status, headers: { 'Content-Type': 'application/json' } });

beforeEach(() => {
  sessionStorage.clear();
  session.signIn('rt_test_token');
});

test('getAll follows `next` through every page, 100 at a time, in order', async () => {
  const pages = {
    '': { items: [1, 2], next: 'id two' },
    'id two': { items: [3, 4], next: 'id/4' },
    'id/4': { items: [5], next: null },
  };
  const calls = serve((url) => json(pages[new URL(url, 'http://x').searchParams.get('after') ?? '']));
  const items = await api.getAll('/api/v1/recordings');
  assert.deepEqual(items, [1, 2, 3, 4, 5]);
  assert.deepEqual(calls.map((c) => c.url), [
    '/api/v1/recordings?limit=100',
    '/api/v1/recordings?limit=100&after=id%20two',
    '/api/v1/recordings?limit=100&after=id%2F4',
  ]);
});

test('getAll keeps a query the URL already has and stops at `max` items', async () => {
  let n = 0;
  const calls = serve(() => {
    n += 1;
    return json({ items: Array.from({ length: 100 }, (_, i) => (n - 1) * 100 + i), next: `after-${n}` });
  });
  const items = await api.getAll('/api/v1/evaluations?recording=r1', 250);
  assert.equal(calls.length, 3, 'three pages reach 250');
  assert.equal(items.length, 300);
  assert.equal(calls[0].url, '/api/v1/evaluations?recording=r1&limit=100');
  assert.equal(calls[2].url, '/api/v1/evaluations?recording=r1&limit=100&after=after-2');
});

test('every call carries the signed-in token', async () => {
  const calls = serve(() => json({ items: [], next: null }));
  await api.getAll(api.urls.models);
  assert.equal(calls[0].headers.Authorization, 'Bearer rt_test_token');
  session.signOut();
  await api.getAll(api.urls.models);
  assert.equal(calls[1].headers.Authorization, undefined, 'no token once signed out');
});

test('a problem+json answer is thrown as an ApiError with the server\'s detail; a 401 signs out', async () => {
  serve(() => json({ type: 'about:blank#not-found', title: 'Not Found', detail: 'no recording r9' }, 404));
  await assert.rejects(api.getJson(api.urls.recording('r9')), (e) => {
    assert.ok(e instanceof api.ApiError);
    assert.equal(e.status, 404);
    assert.equal(e.message, 'no recording r9');
    assert.equal(e.type, 'about:blank#not-found');
    return true;
  });
  assert.equal(session.token(), 'rt_test_token', 'a 404 keeps the session');
  let told;
  session.onSignOut((m) => { told = m; });
  serve(() => new Response('<html>expired</html>', { status: 401, statusText: 'Unauthorized' }));
  await assert.rejects(api.call(api.urls.recordings), (e) => e instanceof api.ApiError && e.status === 401 && e.message === '401 Unauthorized');
  assert.equal(session.token(), null, 'a 401 signs out');
  assert.equal(told, 'signed out: 401 Unauthorized');
});

test('ids are encoded into the paths', () => {
  assert.equal(api.urls.recording('a/b c'), '/api/v1/recordings/a%2Fb%20c');
  assert.equal(api.urls.overlay('e 1', 7), '/api/v1/evaluations/e%201/frames/7/overlay.jpg');
});
