/**
 * A button per key pose, grouped by expression class, plus a reset button.
 */
export class KeyPoseButtons {
  /**
   * @param {Array<{name: string, class: string, intensity: number}>} keyPoses - The character's key poses.
   * @param {string[]} classes - Class order for the groups; classes not listed follow in order of appearance.
   * @param {{onPose: function(Object): void, onReset: function(): void}} callbacks - Called when the user
   *   picks a pose (with the pose) or asks for the rest pose.
   */
  constructor(keyPoses, classes, { onPose, onReset }) {
    /**
     * The buttons' container.
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('div');
    this.element.className = 'key-poses';

    this.#poses = new Map(keyPoses.map((pose) => [pose.name, pose]));
    this.#onPose = onPose;
    this.#onReset = onReset;

    const order = [...new Set([...classes, ...keyPoses.map((pose) => pose.class)])];
    for (const className of order) {
      const members = keyPoses
        .filter((pose) => pose.class === className)
        .sort((a, b) => a.intensity - b.intensity);
      if (members.length === 0) continue;
      const group = document.createElement('div');
      group.className = 'key-pose-class';
      group.dataset.class = className;
      const label = document.createElement('span');
      label.className = 'key-pose-class-name';
      label.textContent = className;
      group.append(label);
      for (const pose of members) {
        const button = document.createElement('button');
        button.type = 'button';
        button.dataset.pose = pose.name;
        button.textContent = pose.name.startsWith(`${className}-`) ? pose.name.slice(className.length + 1) : pose.name;
        button.title = `${pose.name} (intensity ${pose.intensity})`;
        button.setAttribute('aria-label', `${className} pose ${pose.name}`);
        group.append(button);
      }
      this.element.append(group);
    }

    const reset = document.createElement('button');
    reset.type = 'button';
    reset.className = 'reset';
    reset.dataset.action = 'reset';
    reset.textContent = 'Reset';
    reset.title = 'Back to the rest pose and the starting camera';
    this.element.append(reset);
  }

  #poses;
  #onPose;
  #onReset;
  #handleClick = (event) => {
    const button = event.target.closest('button');
    if (!button || !this.element.contains(button)) return;
    if (button.dataset.action === 'reset') this.#onReset();
    else if (this.#poses.has(button.dataset.pose)) this.#onPose(this.#poses.get(button.dataset.pose));
  };

  /**
   * Starts listening to the buttons.
   */
  connect() {
    this.element.addEventListener('click', this.#handleClick);
  }

  /**
   * Stops listening to the buttons.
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
