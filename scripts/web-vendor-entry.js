// The libraries the page's 3D view uses, bundled into one minified module
// (assets/vendor/view3d-libs.min.js) by scripts/refresh-web-vendor.sh: only the three.js names
// view3d.js uses (esbuild drops the rest of three.js), its OrbitControls and urdf-loader. One
// file of 0.66 MB instead of ten modules of 2.4 MB: the page's module graph is what its ready
// time waits for. Add a name here when view3d.js needs one more, and run the script.
export {
    AxesHelper,
    BoxGeometry,
    CanvasTexture,
    Color,
    DirectionalLight,
    DoubleSide,
    GridHelper,
    Group,
    HemisphereLight,
    Mesh,
    MeshBasicMaterial,
    MeshStandardMaterial,
    PerspectiveCamera,
    PlaneGeometry,
    Scene,
    WebGLRenderer,
} from 'three';
export { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
export { default as URDFLoader } from 'urdf-loader';
