"""The pure guidance core.

Nothing in this package opens a socket, reads a clock or a file, logs, or imports
pymavlink: time and measurements arrive as arguments (STYLE.md, practice 1). A test
checks these imports.
"""
