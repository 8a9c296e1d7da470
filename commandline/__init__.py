"""What every command of the project shares, importable from any layer (it imports no other first-party package):

- `exit_codes`: the one `ExitCode` enum, the `CommandError` family whose message is one line naming the
  problem and the fix, and `run_command`, which prints such an error or an interruption as that one line;
- `files`: writability probes, free-space checks, atomic writes and file SHA-256;
- `interrupts`: SIGTERM handled as Ctrl-C.
"""
