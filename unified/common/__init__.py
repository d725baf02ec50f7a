"""What every layer shares: user errors (`errors`), name registries (`registry`), files read without running
code (`safe_io`) and action-spec helpers (`specs`). Imports nothing else of unified."""
