// Web unit tests (npm test runs them): tests/web/**/*.test.js in Node. The app's build config is web/vite.config.js.
import { defineConfig } from 'vitest/config';
import { manifestValidatorPlugin } from './web/build/manifestValidatorPlugin.js';

export default defineConfig({
  plugins: [manifestValidatorPlugin()],
  test: {
    include: ['tests/web/**/*.test.js'],
    environment: 'node',
  },
});
