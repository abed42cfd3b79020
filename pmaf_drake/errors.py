"""Error types with messages a user can act on."""


class ScenarioError(ValueError):
    """A scenario field has a bad value.

    ``field`` is the dotted path of the field (``obstacles[2].radii``) or a command-line argument
    (``--output``), ``problem`` says what is wrong.
    """

    def __init__(self, field: str, problem: str):
        self.field = field
        self.problem = problem
        what = "argument" if field.startswith("--") else "scenario field"
        super().__init__(f"{what} '{field}': {problem}")


class SensorError(RuntimeError):
    """A sensor or upstream system delivered unusable data (NaN, wrong shape)."""
