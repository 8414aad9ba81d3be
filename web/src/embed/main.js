import { CameraControlsFeature } from './CameraControlsFeature.js';
import { CharacterElement } from './CharacterElement.js';
import { ExpressionFeature } from './ExpressionFeature.js';
import { FaceFeature } from './FaceFeature.js';

/**
 * `<exprgen-character>`: an ExprGen character for other people's pages.
 *
 * ```html
 * <script type="module" src="https://exprgen.example/embed/exprgen-character.js"></script>
 * <exprgen-character character="mira" expression="joy" camera-controls></exprgen-character>
 * ```
 *
 * See CharacterElement.js (character, manifest, src; `load` and `error` events), ExpressionFeature.js
 * (expression, pose, rig), FaceFeature.js (photo, photo-input, camera-input, showPhoto(), startCamera();
 * `transfer` events) and CameraControlsFeature.js (camera-controls).
 */
export class ExprgenCharacter extends CameraControlsFeature(FaceFeature(ExpressionFeature(CharacterElement))) {}

// A page may load the script twice (two widgets' snippets); the first definition stands.
if (!customElements.get('exprgen-character')) customElements.define('exprgen-character', ExprgenCharacter);
