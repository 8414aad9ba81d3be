import { readFileSync, writeFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { describe, expect, it } from 'vitest';
import { ArkitRig } from '../../web/src/rigs/ArkitRig.js';
import { VrmRig } from '../../web/src/rigs/VrmRig.js';

// The drivers' outputs on fixed rigs, shared with the Python twins' test (tests/python/test_avatar_rigs.py), so
// `exprgen evaluate avatars` renders what the page would show. EXPRGEN_WRITE_FIXTURE=1 writes them anew.
const repo = new URL('../../', import.meta.url);
const fixturePath = fileURLToPath(new URL('tests/fixtures/avatar-drivers.json', repo));
const fixture = JSON.parse(readFileSync(fixturePath, 'utf8'));
const manifest = JSON.parse(readFileSync(fileURLToPath(new URL('models/manifest.json', repo)), 'utf8'));
const primary = manifest.characters.find((entry) => entry.name === fixture.primary);

/** Every driver's output for every rig of the fixture: `{arkit: {rig: out}, vrm: {binding: {rig: out}}}`. */
function outputs() {
  const arkit = ArkitRig.bind(fixture.arkitParameters);
  const each = (driver) => Object.fromEntries(Object.entries(fixture.rigs)
    .map(([name, rig]) => [name, driver.rigFromPrimary(rig)]));
  return {
    arkit: each(arkit),
    vrm: Object.fromEntries(Object.entries(fixture.vrmExpressions)
      .map(([binding, names]) => [binding, each(VrmRig.bind(names, primary))])),
  };
}

describe('avatar drivers against the shared fixture', () => {
  it('give the values the Python twins are tested against', () => {
    const actual = outputs();
    if (process.env.EXPRGEN_WRITE_FIXTURE === '1') {
      fixture.expected = actual;
      writeFileSync(fixturePath, `${JSON.stringify(fixture, null, 1)}\n`);
    }
    const flat = (tree, path = []) => (typeof tree === 'number' ? [[path.join(' / '), tree]]
      : Object.entries(tree).flatMap(([key, value]) => flat(value, [...path, key])));
    const expected = flat(fixture.expected);
    expect(expected.length).toBe(flat(actual).length);
    const got = new Map(flat(actual));
    for (const [where, value] of expected) expect(got.get(where), where).toBeCloseTo(value, 6);
  });
});
