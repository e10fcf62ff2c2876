//! The official JSON schemas of the `foxglove.*` types omnifuzz writes, as Foxglove
//! publishes them: `official/*.json` are the text of `@foxglove/schemas` 2.1.0
//! (`jsonschema` export; MIT licence, © Foxglove Technologies), unchanged — Foxglove's
//! parser loads the official text where an abridged copy was refused. The node check
//! (`tests/foxglove/check.mjs`) holds each file to the package's text.

/// `foxglove.PoseInFrame`.
pub fn pose_in_frame() -> String {
    include_str!("official/PoseInFrame.json").to_string()
}

/// `foxglove.SceneUpdate` (with `SceneEntity` and its primitives).
pub fn scene_update() -> String {
    include_str!("official/SceneUpdate.json").to_string()
}
