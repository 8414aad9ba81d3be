import { CameraControlsFeature } from './CameraControlsFeature.js';
import { CharacterElement } from './CharacterElement.js';
import { ExpressionFeature } from './ExpressionFeature.js';
import { PhotoFeature } from './PhotoFeature.js';

/**
 * `<exprgen-character>`: an ExprGen character for other people's pages.
 *
 * ```html
 * <script type="module" src="https://exprgen.example/embed/exprgen-character.js"></script>
 * <exprgen-character character="mira" expression="joy" camera-controls></exprgen-character>
 * ```
 *
 * See CharacterElement.js (character, manifest, src; `load` and `error` events), ExpressionFeature.js
 * (expression, pose, rig), PhotoFeature.js (photo, photo-input, showPhoto(); `transfer` events) and
 * CameraControlsFeature.js (camera-controls).
 */
export class ExprgenCharacter extends CameraControlsFeature(PhotoFeature(ExpressionFeature(CharacterElement))) {}

// A page may load the script twice (two widgets' snippets); the first definition stands.
if (!customElements.get('exprgen-character')) customElements.define('exprgen-character', ExprgenCharacter);
