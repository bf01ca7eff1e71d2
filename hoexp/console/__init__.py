"""The operator console: the controller that runs a subject's session through loop processes
(``controller``) and its Textual UI (``tui``). Needs the ``station`` extra."""
