"""PlatformIO post-script: the glove's flash/RAM budget (check_size.py) after ``checkprogsize``.

``checkprogsize`` only fails beyond the whole chip; the Makefile route fails beyond half of it.
Adding an action to that always-built alias gives ``pio run`` (and ``-t upload``, which depends
on it) the same budget and the same report line as ``make uno``.
"""

import os
import subprocess

Import("env")  # noqa: F821  (SCons injects Import into extra scripts)

CHECK_SIZE = os.path.join(env.subst("$PROJECT_DIR"), "firmware", "glove", "tools", "check_size.py")  # noqa: F821


def check_budget(target, source, env):  # pylint: disable=unused-argument
    """Run check_size.py on the linked ELF with the build's PATH (where avr-size is)."""
    elf = env["PIOMAINPROG"][0].get_abspath()
    sysenv = dict(os.environ, PATH=env["ENV"]["PATH"])
    return subprocess.run([env.subst("$PYTHONEXE"), CHECK_SIZE, elf], env=sysenv).returncode


env.Alias("checkprogsize", [], env.VerboseAction(check_budget, "Checking the glove's flash/RAM budget"))  # noqa: F821
