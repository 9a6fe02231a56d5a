"""The python checks' bookkeeping: each failed check is kept with what it says, and the check ends with one summary
line and an exit code (0 when every check held)."""


class Checks:
    def __init__(self, name):
        self.name = name
        self.failures = []

    def __call__(self, cond, what):
        """Keeps `what` as a failure unless `cond` holds."""
        if not cond:
            self.failures.append(what)

    def fail(self, what):
        self.failures.append(what)

    def report(self):
        for f in self.failures:
            print("FAIL:", f)
        print(f"{self.name}:", "ok" if not self.failures else f"{len(self.failures)} failures")
        return 1 if self.failures else 0
