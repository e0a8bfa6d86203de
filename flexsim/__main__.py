"""``python -m flexsim``: the command line (:mod:`flexsim.cli`)."""

from flexsim.cli import entry

if __name__ == "__main__":
    entry()
