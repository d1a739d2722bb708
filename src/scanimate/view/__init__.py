"""The web viewer: a self-contained static folder (three.js, vendored) for a rigged avatar."""
