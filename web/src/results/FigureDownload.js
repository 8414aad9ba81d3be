const SVG_NS = 'http://www.w3.org/2000/svg';
const LEGEND_HEIGHT = 24;
const PNG_SCALE = 2; // a PNG sharp enough for a paper's figure

/**
 * A results figure as a file: its chart's SVG, standing alone (the page's colour scheme and the HTML legend
 * written into it), or that SVG drawn into a PNG.
 */
export class FigureDownload {
  /**
   * @param {HTMLElement} figure - A `<figure>` Observable Plot drew, with one `svg` of class `results-chart`.
   * @param {ReadonlyArray<{label: string, color: string}>} [legend] - Swatches to write above the chart.
   */
  constructor(figure, legend = []) {
    const chart = figure.querySelector('svg.results-chart');
    if (!chart) throw new Error('FigureDownload: the figure has no svg.results-chart');
    /** @type {SVGSVGElement} */
    this.chart = chart;
    /** @type {ReadonlyArray<{label: string, color: string}>} */
    this.legend = legend;
  }

  /**
   * The chart as a standalone SVG document: black on white whatever the page's scheme, the legend on top.
   *
   * @returns {string}
   */
  svg() {
    const copy = this.chart.cloneNode(true);
    const width = Number(this.chart.getAttribute('width'));
    const height = Number(this.chart.getAttribute('height')) + (this.legend.length ? LEGEND_HEIGHT : 0);
    copy.setAttribute('xmlns', SVG_NS);
    copy.setAttribute('width', String(width));
    copy.setAttribute('height', String(height));
    copy.setAttribute('viewBox', `0 ${this.legend.length ? -LEGEND_HEIGHT : 0} ${width} ${height}`);
    copy.setAttribute('style', 'color: black; background: white; font: 12px sans-serif');
    const background = document.createElementNS(SVG_NS, 'rect');
    Object.entries({ x: 0, y: this.legend.length ? -LEGEND_HEIGHT : 0, width, height, fill: 'white' })
      .forEach(([name, value]) => background.setAttribute(name, String(value)));
    copy.prepend(background);
    let x = 8;
    for (const { label, color } of this.legend) {
      const swatch = document.createElementNS(SVG_NS, 'rect');
      Object.entries({ x, y: -LEGEND_HEIGHT + 6, width: 12, height: 12, fill: color })
        .forEach(([name, value]) => swatch.setAttribute(name, String(value)));
      const text = document.createElementNS(SVG_NS, 'text');
      Object.entries({ x: x + 16, y: -LEGEND_HEIGHT + 16, fill: 'black', 'text-anchor': 'start' })
        .forEach(([name, value]) => text.setAttribute(name, String(value)));
      text.textContent = label;
      copy.append(swatch, text);
      x += 24 + 8 * label.length;
    }
    return new XMLSerializer().serializeToString(copy);
  }

  /**
   * The SVG drawn at twice its size into a PNG.
   *
   * @returns {Promise<Blob>}
   */
  async png() {
    const url = URL.createObjectURL(new Blob([this.svg()], { type: 'image/svg+xml' }));
    try {
      const image = new Image();
      image.src = url;
      await image.decode();
      const canvas = document.createElement('canvas');
      canvas.width = image.naturalWidth * PNG_SCALE;
      canvas.height = image.naturalHeight * PNG_SCALE;
      const context = canvas.getContext('2d');
      context.scale(PNG_SCALE, PNG_SCALE);
      context.drawImage(image, 0, 0);
      return await new Promise((resolve, reject) => canvas.toBlob(
        (blob) => (blob ? resolve(blob) : reject(new Error('FigureDownload: the PNG could not be made'))), 'image/png'));
    } finally {
      URL.revokeObjectURL(url);
    }
  }

  /**
   * Saves the figure as `name`.svg or `name`.png through the browser's download.
   *
   * @param {'svg'|'png'} format
   * @param {string} name - The file's name without its extension.
   * @returns {Promise<void>}
   */
  async save(format, name) {
    const blob = format === 'png' ? await this.png() : new Blob([this.svg()], { type: 'image/svg+xml' });
    FigureDownload.saveBlob(blob, `${name}.${format}`);
  }

  /**
   * Hands `blob` to the browser as a download named `filename`.
   *
   * @param {Blob} blob
   * @param {string} filename
   */
  static saveBlob(blob, filename) {
    const url = URL.createObjectURL(blob);
    const link = Object.assign(document.createElement('a'), { href: url, download: filename });
    link.click();
    URL.revokeObjectURL(url);
  }
}
