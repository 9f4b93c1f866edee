//! Every kind of diagnostic, in one table: its stable code (`E0001`, ... like rustc's), a
//! title, the message templates it is reported with (`{…}` marks a part filled in from the
//! file) and a longer explanation with an example and its fix (`crowdspec explain CODE`).
//!
//! Codes are stable: a code is never reused for another kind; new kinds get new numbers.
//! A test checks that every code has a fixture under `tests/lang/fixtures/errors/` whose
//! snapshot shows it, and that each reported message fits one of its code's templates.

macro_rules! codes {
    ($(
        $(#[$doc:meta])*
        $var:ident = $code:literal, $title:literal,
        [$($template:literal),+ $(,)?],
        $explain:literal;
    )+) => {
        /// A kind of diagnostic (see the module documentation).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
        pub enum Code {
            $($(#[$doc])* $var,)+
        }

        impl Code {
            /// Every code, in number order.
            pub const ALL: &'static [Code] = &[$(Code::$var,)+];

            /// The stable code, such as `E0001`.
            pub fn as_str(self) -> &'static str {
                match self { $(Code::$var => $code,)+ }
            }

            /// A one-line title of the kind.
            pub fn title(self) -> &'static str {
                match self { $(Code::$var => $title,)+ }
            }

            /// The forms of message reported under this code; `{…}` is filled in.
            pub fn templates(self) -> &'static [&'static str] {
                match self { $(Code::$var => &[$($template),+],)+ }
            }

            /// The longer explanation: what it means, an example and its fix.
            pub fn explanation(self) -> &'static str {
                match self { $(Code::$var => $explain,)+ }
            }
        }
    };
}

codes! {
    Syntax = "E0001", "unexpected token",
    ["expected {what}, found {found}", "expected `,` or `{close}`, found {found}",
     "unexpected end of file", "unexpected `{c}` after `{key}`", "`{name}` is not a key",
     "space between `{name}` and `(`"],
"An entry is `KEY VALUE...` or `KEY { ... }`, one per line (or separated by `;`); lists
are `[a, b]`, points `(x, y)`, calls `name(args)`. Something else stood where the parser
expected one of these.

Example:
    robot {
      start (1 m 0 m)
    }

Fix: separate the parts of a point or list with `,`:
    robot {
      start (1 m, 0 m)
    }";

    UnbalancedBrace = "E0002", "unbalanced braces",
    ["unmatched `}`", "unexpected end of file: unclosed `{`", "this `}` closes its block too early"],
"Every `{` needs the `}` that closes it. An extra `}` closes a block early; a missing
one leaves a block open to the end of the file. When a `}` is left over, the one blamed
is the first `}` whose indentation does not match the line that opened its block: the
one that most likely closed it too early.

Example:
    scenario s {
      world {
        corridor { length 12 m; width 3 m }
    }

Fix: close `world` before the scenario's own `}`:
    scenario s {
      world {
        corridor { length 12 m; width 3 m }
      }
    }";

    BadString = "E0003", "malformed string",
    ["unterminated string", "unknown escape `{escape}`"],
"A string runs from `\"` to the next `\"` on the same line. The escapes are `\\\\`, `\\\"`,
`\\n` and `\\t`.

Example:
    import \"base.crowd as base

Fix: close the string:
    import \"base.crowd\" as base";

    BadCharacter = "E0004", "unexpected character",
    ["unexpected character `{c}`"],
"The character cannot start any token of the language (names, numbers with units,
strings, brackets, `,`, `;`, `=`). Often a pasted typographic character (a non-breaking
space, a curly quote, a unicode minus) or a stray symbol.

Example:
    width 3 m @

Fix: remove it, or type the ASCII character it stands for:
    width 3 m";

    NumberOutOfRange = "E0005", "number out of range",
    ["number `{text}` is out of range",
     "{what} is out of range: {value} is larger than {max} in SI units"],
"A number must be finite and, in SI units, of a magnitude the simulation can represent.

Example:
    length 1e999 m

Fix: write the intended value:
    length 12 m";

    TooDeep = "E0006", "input beyond the parser's limits",
    ["nesting deeper than {max} levels", "the file is too large: {len} bytes, the limit is {limit}"],
"The parser has two guards against runaway input: blocks and brackets nest at most a
fixed number of levels deep, and a file is less than 4 GiB (byte offsets are held in
32 bits). No real scenario comes near either: the file is probably generated or broken.

Example:
    [[[[[[[[[[ ... ]]]]]]]]]]  (hundreds deep)

Fix: flatten the structure (a scenario needs at most a handful of levels), or split a
generated file of several GiB into files that import each other.";

    CommentInBrackets = "E0007", "comment inside brackets",
    ["comment inside brackets"],
"Comments (`# ...`) stand between entries. Inside a list, point or call the formatter
could not keep them, so they are refused.

Example:
    waypoints [(1 m, 0 m), # turn here
               (5 m, 1 m)]

Fix: put the comment on the line above the entry:
    # turn at the second point
    waypoints [(1 m, 0 m), (5 m, 1 m)]";

    LanguageVersion = "E0008", "language-version line",
    ["empty scenario file", "missing language-version line",
     "malformed language-version line", "duplicate language-version line",
     "unsupported language version `{version}`"],
"Every file starts with the language version it is written in, `crowdspec 1`, once.

Example:
    scenario s { ... }

Fix: add the version line first:
    crowdspec 1
    scenario s { ... }";

    NotUtf8 = "E0009", "not UTF-8 text",
    ["the file is not valid UTF-8 text"],
"Scenario files are UTF-8 text. The named byte starts an invalid UTF-8 sequence: the
file is binary, or saved in another encoding (Latin-1, UTF-16).

Fix: save the file as UTF-8 (e.g. `iconv -f latin1 -t utf-8`), or name the right file.";

    Import = "E0010", "import problem",
    ["cannot read `{file}`: {why}", "cannot read imported file `{file}`: {why}",
     "import cycle: {chain}", "malformed import", "duplicate import name `{name}`",
     "unknown import `{name}`"],
"`import \"PATH\" as NAME` loads another file (the path relative to the importing file)
and makes its scenarios and bases available as `NAME.scenario`. The file must exist,
must not import itself (directly or through others), and each import needs its own name.

Example:
    import \"bases.crowd\" as base
    scenario s extends bse.corridor { ... }

Fix: use the name the import was given:
    scenario s extends base.corridor { ... }";

    UnknownKey = "E0011", "unknown key",
    ["unknown key `{key}` in {what}", "unknown top-level key `{key}`"],
"Each block accepts a fixed set of keys (the spec lists them; an editor with
`crowdspec lsp` completes them). The hint names the closest key, or where the key
belongs when it is valid in another block.

Example:
    robot {
      radious 0.3 m
    }

Fix:
    robot {
      radius 0.3 m
    }";

    DuplicateKey = "E0012", "set twice",
    ["duplicate `{key}` in {what}", "duplicate `{key}`", "`{key}` is already set by `{base}`",
     "`{word}` given twice", "argument `{arg}` of `{f}` given twice"],
"A setting appears once per block. In a scenario that extends a base, replacing a
base's setting is explicit: `override KEY ...`.

Example:
    base b { runs 100 }
    scenario s extends b { runs 200 }

Fix:
    scenario s extends b { override runs 200 }";

    Missing = "E0013", "missing setting",
    ["missing `{key}` in {what}", "`world` needs a shape", "`expect {kind}` is missing `{word}`",
     "`expect` needs a claim", "`{f}` needs its parameter `{arg}`",
     "`ensemble` needs its model directory", "`{kind}` needs a name"],
"A required key or part is absent. The hint says what to write.

Example:
    robot {
      start (1 m, 0 m)
    }

Fix: give the robot its goal:
    robot {
      start (1 m, 0 m)
      goal (11 m, 0 m)
    }";

    ValueOrBlock = "E0014", "value or block",
    ["`{key}` takes a value, not a block", "`{key}` needs a value",
     "`{key}` takes a block, not a value", "`{key}` needs a block",
     "unexpected value after `{key}`", "`{key}` takes no value", "`{key}` takes no block",
     "`{key}` takes no parameters", "`{key}` takes no arguments", "`{key}` takes one model name",
     "`{kind} {label}` needs a block", "`{key}` needs a model",
     "`world` has more than one shape"],
"Some keys take values (`radius 0.3 m`), others a block (`robot { ... }`); some take
exactly one value. The entry has the wrong form, or too many or too few values.

Example:
    world corridor { length 12 m; width 3 m }

Fix: the shape is a block inside `world`:
    world {
      corridor { length 12 m; width 3 m }
    }";

    WrongType = "E0015", "wrong kind of value",
    ["{what} must be {expected}, found {found}", "{what} must be a point, found {found}",
     "{what} must be a list, found {found}", "{what} must be a whole number, found {found}",
     "{what} must be `true` or `false`", "{what} must be a string, found {found}",
     "{what} lists names, found {found}", "`scene` must be a name such as `zara1`",
     "{what} needs {n} numbers, found {found}", "`runs` takes a run count or `sequential(max: N)`",
     "an assumption is `assume KIND DISTANCE`", "a choice option is a `(weight, value)` pair",
     "malformed `{key}`", "malformed scenario reference"],
"The value has the wrong kind: a number where a point is needed, a string where a name
is needed, a fraction where a whole number is needed, and so on.

Example:
    runs 100.5

Fix:
    runs 100";

    Unit = "E0016", "unit",
    ["unknown unit `{unit}`", "{what} needs a unit: it is {dimension}",
     "wrong unit for {what}: `{unit}` is {dimension}, expected {expected}"],
"Physical quantities carry their unit, in SI with a few named ones: lengths `m`, times `s`,
speeds `m/s`, accelerations `m/s^2`, angles `deg` or `rad`, turn rates `deg/s` or `rad/s`,
forces `N`, masses `kg`, fractions `percent`. Other units (`cm`, `km/h`, ...) are refused
with the conversion in the hint. A bare number or a unit of the wrong dimension is refused
too, so no value is silently read in the wrong unit.

Example:
    width 3

Fix:
    width 3 m";

    OutOfRange = "E0017", "value out of range",
    ["{what} must be {need}, found {found}", "{what} must be at most {max} {unit}, found {found}",
     "{what} must be between {min} and {max}, found {found}",
     "{what} must lie in {range}, found {found}", "{what} must lie in {range}", "`gamma` must lie in (0, 1], found {found}",
     "{n} runs requested, more than the maximum of {max}",
     "`time_limit` is shorter than one time step `dt`"],
"The value has the right kind and unit but lies outside what the setting allows (a
negative radius, a probability above 100 %, a horizon past its limit). The message
gives the allowed range.

Example:
    radius -0.3 m

Fix:
    radius 0.3 m";

    Distribution = "E0018", "distribution",
    ["unknown distribution `{name}`", "unknown argument `{arg}` of `{f}`",
     "too many arguments to `{f}`", "`{f}` is missing its argument `{arg}`",
     "uniform needs low < high, found {low} and {high}", "the standard deviation must be positive",
     "{what} must be {need}, but a normal distribution can take any value",
     "truncated_normal needs low < high", "choice needs at least one option",
     "choice weights must be positive"],
"A value may be drawn per run: `uniform(low, high)`, `normal(mean, sd)`,
`truncated_normal(mean, sd, low, high)`, `choice[(weight, value), ...]`. Its arguments
must make a proper distribution, and its values must be allowed for the setting (a
normal can be negative, so it is refused where only positive values are allowed: use
`truncated_normal`).

Example:
    radius normal(0.3 m, 0.05 m)

Fix:
    radius truncated_normal(0.3 m, 0.05 m, 0.2 m, 0.4 m)";

    UnknownName = "E0019", "unknown name",
    ["unknown obstacle", "unknown noise model `{name}`", "unknown pedestrian behaviour `{name}`",
     "unknown data source", "unknown data source `{name}`", "unknown ETH/UCY scene `{scene}`",
     "unknown predictor", "unknown predictor `{name}`", "unknown constraint",
     "unknown constraint `{name}`", "unknown assumption", "unknown expectation",
     "expected one of {list} here", "unexpected `{word}` in `expect {kind}`",
     "unknown `{what}` value", "unknown solver mode"],
"The word names none of the things it can name here (obstacle kinds, noise models,
behaviours, predictors, constraints, expectations, ...). The hint lists the valid ones
or the closest.

Example:
    expect colision below 5 percent

Fix:
    expect collision below 5 percent";

    DuplicateName = "E0020", "duplicate name",
    ["duplicate scenario name `{name}`", "duplicate pedestrian name `{name}`",
     "duplicate expectation `{id}`"],
"Scenarios, pedestrians and expectations are named in results and reports, so a name is
used once (per file for scenarios, per scenario for the others).

Example:
    pedestrian p { ... }
    pedestrian p { ... }

Fix:
    pedestrian p1 { ... }
    pedestrian p2 { ... }";

    UnusedNoiseModel = "E0021", "unused noise model",
    ["noise model `{name}` is never used",
     "scenario `{name}` never uses the noise model `{noise}` it inherits"],
"A `noise NAME { ... }` block that no pedestrian or sensor names is probably a typo in a
name elsewhere, so it is refused.

Example:
    noise sensing { sensing 0.05 m }
    pedestrian p { noise sensng ... }

Fix: name it where it is meant to be used, or remove it.";

    Placement = "E0022", "impossible placement",
    ["the robot ({size} m across) does not fit in the corridor ({width} m wide)",
     "the {what} ({x} m, {y} m) lies outside the corridor", "the {what} lies outside the room",
     "the {what} lies inside an obstacle", "the goal is within `goal_tolerance` of the start",
     "{n} pedestrians would stand on top of each other", "a waypoint of {who} {problem}",
     "pedestrian `{name}` starts at {t} s, not before the time limit ({limit} s): it never appears"],
"A start, goal, waypoint or pedestrian lies where nothing can be: outside the world,
inside an obstacle or wall, on top of another, or (for a pedestrian) after the episode
has ended. Every run would fail for a reason that is not the planner's.

Example:
    corridor { length 12 m; width 3 m }
    robot { start (1 m, 2 m) ... }

Fix: move it into free space:
    robot { start (1 m, 0 m) ... }";

    Shape = "E0023", "malformed shape or path",
    ["{what} needs at least 3 vertices, found {n}", "{what} crosses itself (edges {a} and {b})",
     "{what} has zero area", "the vertices of `room` run clockwise",
     "`waypoints` needs at least 2 points"],
"Polygons (rooms, obstacles) need at least three vertices, counter-clockwise, without
crossing edges; a path needs at least two points.

Example:
    room [(0 m, 0 m), (0 m, 5 m), (5 m, 5 m), (5 m, 0 m)]

Fix: list the vertices counter-clockwise:
    room [(0 m, 0 m), (5 m, 0 m), (5 m, 5 m), (0 m, 5 m)]";

    Statistics = "E0024", "expectation cannot be decided",
    ["expectation `{id}` is too tight to ever pass within {max} runs",
     "{n} runs can never pass expectation `{id}`: at least {need} are needed",
     "{what} has no expectations"],
"A claim `P(bad event) < delta` passes at the chosen confidence only when its one-sided
bound falls below `delta`; with too few runs that cannot happen even with no bad event at
all, so the check could only ever be INCONCLUSIVE. A scenario without any `expect` has
nothing to decide.

Example:
    runs 20
    expect collision below 5 percent

Fix: at 95 % confidence the claim needs at least 59 runs:
    runs 59
    expect collision below 5 percent";

    Data = "E0025", "recorded data",
    ["cannot read the recording: {why}",
     "`window_start` lies past the end of the recording ({span} s from its first frame to its last)",
     "`react` needs a recording with at least two frames of one pedestrian (a velocity to follow)",
     "data file `{file}` not found",
     "this scenario replays data (`{file}`) but no data directory is set",
     "data directory `{dir}` does not exist",
     "data file `{file}` not found in the data directory `{dir}`"],
"Replayed pedestrians come from recordings in the data directory (`--data-dir` or
`CROWDSPEC_DATA`, holding `ethucy/` and `hermes/`). The file must exist there and the
replay window must lie inside the recording (`window_start` counts from its first
frame).

Example:
    crowdspec check scenarios/data/zara1.crowd

Fix: name the data directory:
    crowdspec --data-dir ../shared/data check scenarios/data/zara1.crowd";

    Model = "E0026", "predictor model",
    ["the ensemble `{model}` was trained for split `{split}`, whose training data holds the `{scene}` scene",
     "model directory `{model}` not found"],
"A learned predictor names its model folder (relative to the scenario file or its
parents, or absolute). Scoring it on a scene its training data held would overstate its
accuracy, so that is refused.

Example:
    predictor { kind ensemble(\"models/zara1\") }  (in a scene replaying zara1)

Fix: use the model trained with that scene held out:
    predictor { kind ensemble(\"models/eth\") }";

    NeedsReactive = "E0027", "needs a reactive pedestrian",
    ["`{key}` needs a reactive pedestrian"],
"Crowd-model parameters apply only to pedestrians that react (`behavior social_force` or
`orca`); on a scripted pedestrian they would do nothing.

Example:
    pedestrian p { waypoints [...]; sees_robot false }

Fix: make the pedestrian reactive:
    pedestrian p { waypoints [...]; behavior social_force; sees_robot false }";

    CollisionFilter = "E0028", "collision filter",
    ["`collision()` names no kind of collision", "a wall collision is always the robot's"],
"`expect collision(...)` counts only the named kinds of collision (with pedestrians,
with walls, whose fault); an empty filter counts nothing, and a wall collision cannot be
blamed on a pedestrian.

Example:
    expect collision() below 5 percent

Fix:
    expect collision(with: pedestrian) below 5 percent";

    Extends = "E0029", "extends, override or sweep",
    ["`extends` cycle: {chain}", "unknown scenario or base `{name}`",
     "`override` does not apply to `obstacle`", "`override {key}` in a scenario that extends nothing",
     "`override {key}`: `{base}` does not set `{key}`",
     "a sweep needs at least one value", "malformed sweep",
     "the sweeps expand into {n} scenarios, more than {max}", "{sweep_problem}"],
"`scenario NAME extends BASE { ... }` starts from a base (of this file, or `IMPORT.BASE`
of an imported one); `override KEY ...` replaces a base's setting (one the base does not
set is refused: it would hide a typo); `sweep PATH in [...]`
expands a scenario into one member per value (several sweeps combine every value with
every other).

Example:
    import \"base.crowd\" as base
    scenario s extends corridor { ... }

Fix: name the import:
    scenario s extends base.corridor { ... }";

    Internal = "E0030", "internal error",
    ["internal error: scenario `{name}` could not be compiled"],
"The checker accepted the scenario but the compiler could not build it: a bug in
crowdspec, not in the file.

Fix: please report it with the file attached.";
}

impl Code {
    /// The code named `text` (`E0001`, case-insensitive), if any.
    pub fn parse(text: &str) -> Option<Code> {
        let t = text.trim();
        Code::ALL
            .iter()
            .copied()
            .find(|c| c.as_str().eq_ignore_ascii_case(t))
    }

    /// The full text `crowdspec explain CODE` prints.
    pub fn explain(self) -> String {
        format!(
            "{}: {}\n\nReported as:\n{}\n\n{}\n",
            self.as_str(),
            self.title(),
            self.templates()
                .iter()
                .map(|t| format!("    {t}"))
                .collect::<Vec<_>>()
                .join("\n"),
            self.explanation()
        )
    }

    /// Whether `message` has the form of one of this code's templates (`{…}`: any text).
    pub fn fits(self, message: &str) -> bool {
        self.templates().iter().any(|t| fits_template(message, t))
    }
}

impl std::fmt::Display for Code {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// The literal parts of a template, split at its `{name}` placeholders.
fn template_parts(template: &str) -> Vec<&str> {
    let mut parts = Vec::new();
    let mut rest = template;
    let mut start = 0;
    let mut i = 0;
    let b = template.as_bytes();
    while i < b.len() {
        if b[i] == b'{' {
            let close = b[i + 1..]
                .iter()
                .position(|c| !(c.is_ascii_lowercase() || *c == b'_'));
            if let Some(n) = close
                && n > 0
                && b[i + 1 + n] == b'}'
            {
                parts.push(&template[start..i]);
                i += n + 2;
                start = i;
                continue;
            }
        }
        i += 1;
    }
    rest = &rest[start..];
    parts.push(rest);
    parts
}

fn fits_template(message: &str, template: &str) -> bool {
    let parts = template_parts(template);
    let (first, rest) = match parts.split_first() {
        Some(x) => x,
        None => return message.is_empty(),
    };
    let Some(mut tail) = message.strip_prefix(first) else {
        return false;
    };
    fits_rest(&mut tail, rest)
}

/// Each remaining part follows some non-empty filled-in text (backtracking over where).
fn fits_rest(tail: &mut &str, parts: &[&str]) -> bool {
    let Some((part, more)) = parts.split_first() else {
        return tail.is_empty();
    };
    if part.is_empty() && more.is_empty() {
        return !tail.is_empty();
    }
    let mut from = 1;
    while from <= tail.len() {
        if !tail.is_char_boundary(from) {
            from += 1;
            continue;
        }
        if let Some(i) = tail[from..].find(part) {
            let at = from + i;
            let mut next = &tail[at + part.len()..];
            if fits_rest(&mut next, more) {
                return true;
            }
            from = at + 1;
        } else {
            return false;
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_are_unique_and_numbered_in_order() {
        for (i, c) in Code::ALL.iter().enumerate() {
            assert_eq!(c.as_str(), format!("E{:04}", i + 1));
            assert_eq!(Code::parse(&c.as_str().to_lowercase()), Some(*c));
            assert!(
                c.explanation().contains("Fix"),
                "{c}: explanation with a fix"
            );
        }
        assert_eq!(Code::parse("E9999"), None);
    }

    #[test]
    fn templates_match_filled_in_messages_only() {
        let t = "wrong unit for {what}: `{unit}` is {dimension}, expected {expected}";
        assert!(fits_template(
            "wrong unit for `width`: `s` is a time, expected a length",
            t
        ));
        assert!(!fits_template("wrong unit for `width`", t));
        assert!(fits_template("unmatched `}`", "unmatched `}`"));
        assert!(fits_template(
            "unexpected end of file: unclosed `{`",
            "unexpected end of file: unclosed `{`"
        ));
        assert!(!fits_template("unknown unit ``", "unknown unit `{unit}`"));
        assert!(fits_template("a b c", "{x}"));
    }
}
