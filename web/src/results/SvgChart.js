const SVG_NS = 'http://www.w3.org/2000/svg';

/**
 * The drawing helpers the results charts share: an SVG of a given size, and elements in it.
 */
export class SvgChart {
  /**
   * @param {number} width - In SVG units (the chart scales to its container).
   * @param {number} height - In SVG units.
   * @param {string} label - What the chart shows, for screen readers.
   */
  constructor(width, height, label) {
    /**
     * The chart's `<svg>`.
     *
     * @type {SVGSVGElement}
     */
    this.element = document.createElementNS(SVG_NS, 'svg');
    this.element.setAttribute('viewBox', `0 0 ${width} ${height}`);
    this.element.setAttribute('role', 'img');
    this.element.setAttribute('aria-label', label);
    this.element.classList.add('results-chart');
  }

  /**
   * Adds an SVG element.
   *
   * @param {string} name - Its tag, e.g. `rect`.
   * @param {Object<string, string|number>} attributes - Its attributes.
   * @param {string} [text] - Its text content (for `text` and `title`).
   * @param {Element} [parent] - Where to add it (default: the chart).
   * @returns {SVGElement}
   */
  add(name, attributes, text, parent = this.element) {
    const node = document.createElementNS(SVG_NS, name);
    for (const [key, value] of Object.entries(attributes)) node.setAttribute(key, String(value));
    if (text !== undefined) node.textContent = text;
    parent.append(node);
    return node;
  }
}
