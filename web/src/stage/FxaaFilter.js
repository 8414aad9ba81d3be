import { FramebufferTexture, NearestFilter, ShaderMaterial, UniformsUtils, Vector2 } from 'three';
import { FullScreenQuad } from 'three/examples/jsm/postprocessing/Pass.js';
import { FXAAShader } from 'three/examples/jsm/shaders/FXAAShader.js';

/**
 * Smooths the edges of the frame just drawn on screen: copies the finished (tone-mapped, sRGB) image into a
 * texture and draws it back through FXAA.
 *
 * Why not multisampling: software WebGL, which the headless renderer uses, shades every sample of a
 * multisampled buffer, about three times the cost of a frame; and why not three's EffectComposer: it
 * renders into a half-float target and needs a pass for tone mapping before FXAA, two full-screen passes
 * where one 8-bit copy and one pass do. Viewer and renderer share this filter, so they look the same.
 */
export class FxaaFilter {
  constructor() {
    /**
     * The FXAA pass's material; its `tDiffuse` is the copy of the frame.
     *
     * @type {ShaderMaterial}
     */
    this.material = new ShaderMaterial({
      name: 'FxaaFilter',
      uniforms: UniformsUtils.clone(FXAAShader.uniforms),
      vertexShader: FXAAShader.vertexShader,
      fragmentShader: FXAAShader.fragmentShader,
      depthTest: false,
      depthWrite: false,
    });
    this.#quad = new FullScreenQuad(this.material);
  }

  #quad;
  #frame = null;
  #bufferSize = new Vector2();

  #fit(width, height) {
    if (this.#frame && this.#frame.image.width === width && this.#frame.image.height === height) return;
    this.#frame?.dispose();
    this.#frame = new FramebufferTexture(width, height);
    // FXAA samples at texel centres and offsets it computes itself; filtering the copy would blur it.
    this.#frame.minFilter = NearestFilter;
    this.#frame.magFilter = NearestFilter;
    this.material.uniforms.tDiffuse.value = this.#frame;
    this.material.uniforms.resolution.value.set(1 / width, 1 / height);
  }

  /**
   * Filters what `renderer` last drew on screen, in place (following the drawing buffer's size).
   *
   * @param {import('three').WebGLRenderer} renderer - The renderer that drew the frame.
   */
  apply(renderer) {
    const { x, y } = renderer.getDrawingBufferSize(this.#bufferSize);
    this.#fit(x, y);
    renderer.copyFramebufferToTexture(this.#frame);
    const toneMapping = renderer.toneMapping;
    renderer.toneMapping = 0; // the copy is already tone-mapped
    this.#quad.render(renderer);
    renderer.toneMapping = toneMapping;
  }

  /**
   * Frees the copy and the pass.
   */
  dispose() {
    this.#frame?.dispose();
    this.#quad.dispose();
    this.material.dispose();
  }
}
