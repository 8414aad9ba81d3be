/** The sample avatars of `models/avatars/` (models/avatars/README.md), beside the manifest. */
const SAMPLES = [
  { file: 'arkit-head.glb', label: 'an ARKit head' },
  { file: 'mira.vrm', label: 'a VRM 1.0 avatar' },
  { file: 'mira-vrm0.vrm', label: 'a VRM 0.x avatar' },
];

/**
 * Buttons that open the sample avatars as if they were the user's own files, for trying ARKit and VRM rigs
 * with nothing to download: each fetches its file from beside the manifest and hands it on as a File.
 */
export class SampleAvatars {
  /**
   * @param {string} manifestUrl - The manifest's URL; the avatars are in `avatars/` beside it.
   * @param {function(File): void} onFile - Called with the sample's file once fetched.
   * @param {function(string): void} onFailed - Called with a message when a sample cannot be fetched.
   */
  constructor(manifestUrl, onFile, onFailed) {
    /**
     * The buttons, in a group.
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('span');
    this.element.className = 'sample-avatars';
    this.element.append('or try ');
    for (const [index, { file, label }] of SAMPLES.entries()) {
      const button = document.createElement('button');
      button.type = 'button';
      button.dataset.file = file;
      button.textContent = label;
      this.element.append(index === 0 ? '' : index === SAMPLES.length - 1 ? ' or ' : ', ', button);
    }

    this.#base = new URL('avatars/', new URL(manifestUrl, document.baseURI));
    this.#onFile = onFile;
    this.#onFailed = onFailed;
  }

  #base;
  #onFile;
  #onFailed;

  #handleClick = async (event) => {
    const button = event.target.closest('button[data-file]');
    if (!button) return;
    const { file } = button.dataset;
    const url = new URL(file, this.#base);
    let response;
    try {
      response = await fetch(url);
      if (!response.ok) throw new Error(`HTTP ${response.status}`);
      this.#onFile(new File([await response.blob()], file, { type: 'model/gltf-binary' }));
    } catch (error) {
      this.#onFailed(`Could not fetch the sample ${file} (${error.message}); the server serves it at ${url.pathname}`);
    }
  };

  /**
   * Starts listening to the buttons.
   */
  connect() {
    this.element.addEventListener('click', this.#handleClick);
  }

  /**
   * Stops listening.
   */
  disconnect() {
    this.element.removeEventListener('click', this.#handleClick);
  }

  /**
   * Stops listening and removes the buttons from the page.
   */
  dispose() {
    this.disconnect();
    this.element.remove();
  }
}
