// `node --import ./tests/ts-register.mjs --test tests/unit/` (npm test): the unit tests import
// web/src/*.ts through the hooks of ts-hooks.mjs.
import { register } from 'node:module';

register('./ts-hooks.mjs', import.meta.url);
