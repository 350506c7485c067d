"""Allow ``python -m forcetune``."""

from forcetune.cli import main

if __name__ == "__main__":
    main()
