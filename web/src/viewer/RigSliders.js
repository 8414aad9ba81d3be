/** Decimal places a slider shows and steps by. */
const DIGITS = 2;

/**
 * A slider per rig parameter, grouped by face region, in rig order.
 */
export class RigSliders {
  /**
   * @param {Array<{name: string, region: string, au?: string, description?: string}>} parameters - The rig
   *   parameters, in rig order.
   * @param {function(string, number): void} onInput - Called with (parameter name, value) when the user
   *   moves a slider.
   */
  constructor(parameters, onInput) {
    /**
     * The sliders' container.
     *
     * @type {HTMLElement}
     */
    this.element = document.createElement('div');
    this.element.className = 'rig-sliders';

    this.#onInput = onInput;
    this.#inputs = new Map();

    const regions = new Map();
    for (const parameter of parameters) {
      if (!regions.has(parameter.region)) regions.set(parameter.region, []);
      regions.get(parameter.region).push(parameter);
    }
    for (const [region, members] of regions) {
      const group = document.createElement('fieldset');
      group.className = 'rig-region';
      const legend = document.createElement('legend');
      legend.textContent = region;
      group.append(legend);
      for (const parameter of members) group.append(this.#createSlider(parameter));
      this.element.append(group);
    }
  }

  #onInput;
  #inputs;
  #handleInput = (event) => {
    const input = event.target;
    if (!this.#inputs.has(input.name)) return;
    const value = Number(input.value);
    this.#showValue(input, value);
    this.#onInput(input.name, value);
  };

  /**
   * Starts listening to the sliders.
   */
  connect() {
    this.element.addEventListener('input', this.#handleInput);
  }

  /**
   * Stops listening to the sliders.
   */
  disconnect() {
    this.element.removeEventListener('input', this.#handleInput);
  }

  /**
   * Moves the sliders to a rig without calling `onInput`, e.g. while a pose animates.
   *
   * @param {Object<string, number>} rig - Parameter name to value.
   */
  update(rig) {
    for (const [name, input] of this.#inputs) {
      const value = rig[name] ?? 0;
      input.value = String(value);
      this.#showValue(input, value);
    }
  }

  /**
   * Stops listening and removes the sliders from the page.
   */
  dispose() {
    this.disconnect();
    this.element.remove();
  }

  #createSlider(parameter) {
    const label = document.createElement('label');
    label.className = 'rig-slider';
    label.title = [parameter.au, parameter.description].filter(Boolean).join(': ') || parameter.name;
    const name = document.createElement('span');
    name.className = 'rig-slider-name';
    name.textContent = parameter.name;
    const input = document.createElement('input');
    Object.assign(input, { type: 'range', name: parameter.name, min: '0', max: '1', step: String(10 ** -DIGITS) });
    input.value = '0';
    const output = document.createElement('output');
    output.className = 'rig-slider-value';
    label.append(name, input, output);
    this.#inputs.set(parameter.name, input);
    this.#showValue(input, 0);
    return label;
  }

  #showValue(input, value) {
    input.nextElementSibling.value = value.toFixed(DIGITS);
  }
}
