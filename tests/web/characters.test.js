// Every committed character GLB is valid glTF 2.0 (Khronos validator) and matches the manifest.
import { createHash } from 'node:crypto';
import { readFileSync } from 'node:fs';
import { fileURLToPath } from 'node:url';
import { describe, expect, it } from 'vitest';
import { validateBytes } from 'gltf-validator';

const modelsDir = fileURLToPath(new URL('../../models/', import.meta.url));
const manifest = JSON.parse(readFileSync(`${modelsDir}manifest.json`, 'utf8'));

describe('committed characters', () => {
  it('lists the four characters with one primary', () => {
    expect(manifest.characters.map((c) => c.name).sort()).toEqual(['bolt', 'bruno', 'finn', 'mira']);
    expect(manifest.characters.filter((c) => c.role === 'primary').map((c) => c.name)).toEqual(['mira']);
  });

  for (const character of manifest.characters) {
    it(`${character.name}.glb has no validator errors and matches its manifest entry`, async () => {
      const bytes = new Uint8Array(readFileSync(`${modelsDir}${character.file}`));
      expect(bytes.byteLength).toBe(character.bytes);
      expect(bytes.byteLength).toBeLessThan(2 * 1024 * 1024);
      expect(createHash('sha256').update(bytes).digest('hex')).toBe(character.sha256);
      const report = await validateBytes(bytes, { maxIssues: 50 });
      expect(report.issues.messages.filter((m) => m.severity === 0)).toEqual([]);
      expect(report.issues.numErrors).toBe(0);
    });
  }
});
