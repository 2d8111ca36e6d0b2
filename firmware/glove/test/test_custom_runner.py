"""PlatformIO's doctest runner without the registry's doctest library (offline route).

``test_framework = doctest`` makes PlatformIO install ``doctest/doctest`` from its registry;
``test_framework = custom`` loads this file instead. It is PlatformIO's own doctest runner
(output parsing, per-case results) with Debian's doctest-dev headers on the include path.
"""

import os

from platformio.test.runners.doctest import DoctestTestRunner

DOCTEST_INCLUDE_DIR = os.environ.get("DOCTEST_INCLUDE_DIR", "/usr/include/doctest")


class CustomTestRunner(DoctestTestRunner):
    EXTRA_LIB_DEPS = None

    def configure_build_env(self, env):
        if not os.path.isfile(os.path.join(DOCTEST_INCLUDE_DIR, "doctest.h")):
            raise FileNotFoundError(
                f"doctest.h is not in {DOCTEST_INCLUDE_DIR}: install Debian's doctest-dev "
                "(sudo apt-get install doctest-dev) or set DOCTEST_INCLUDE_DIR"
            )
        env.Append(CPPPATH=[DOCTEST_INCLUDE_DIR])
        return env
