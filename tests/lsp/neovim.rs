//! A real client: Neovim, headless, starts `crowdspec lsp` on a broken scenario file and
//! must receive the compiler's diagnostics. CI installs Neovim (`.ci/run`); where `nvim`
//! is absent the test says so and passes without checking.

use std::process::Command;
use std::time::Duration;

use crowdspec::lang::{CompileOptions, compile_file};

/// The Lua side: open the file, attach the server, wait for diagnostics, write them out
/// as `line:column:message` (0-based, newlines in messages as ` | `), quit.
const SCRIPT: &str = r#"
local bin, file, out = os.getenv('CROWDSPEC_BIN'), os.getenv('CROWD_FILE'), os.getenv('CROWD_OUT')
vim.cmd('edit ' .. vim.fn.fnameescape(file))
local buf = vim.api.nvim_get_current_buf()
local id = vim.lsp.start_client({
  name = 'crowdspec',
  cmd = { bin, 'lsp' },
  root_dir = vim.fn.fnamemodify(file, ':h'),
})
vim.lsp.buf_attach_client(buf, id)
local got = vim.wait(20000, function() return #vim.diagnostic.get(buf) > 0 end, 50)
local lines = {}
if got then
  for _, d in ipairs(vim.diagnostic.get(buf)) do
    local msg = d.message:gsub('\n', ' | ')
    table.insert(lines, string.format('%d:%d:%s', d.lnum, d.col, msg))
  end
else
  table.insert(lines, 'TIMEOUT')
end
table.sort(lines)
vim.fn.writefile(lines, out)
vim.lsp.stop_client(id)
vim.cmd('qa!')
"#;

#[test]
fn neovim_receives_the_diagnostics_of_a_broken_scenario() {
    let have = Command::new("nvim")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if !have {
        println!(
            "SKIPPED neovim_receives_the_diagnostics_of_a_broken_scenario: `nvim` is not installed (CI installs Debian's `neovim`)"
        );
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("broken.crowd");
    // two independent errors: a missing unit and an unknown key
    let text = crate::lang::scenario_with("  seeed 3").replace("width 3 m", "width 3");
    std::fs::write(&file, &text).unwrap();
    let script = dir.path().join("attach.lua");
    std::fs::write(&script, SCRIPT).unwrap();
    let out = dir.path().join("diagnostics.txt");
    let mut child = Command::new("nvim")
        .args(["--headless", "--clean", "-n", "-i", "NONE", "-c"])
        .arg(format!("luafile {}", script.display()))
        .env("CROWDSPEC_BIN", env!("CARGO_BIN_EXE_crowdspec"))
        .env("CROWD_FILE", &file)
        .env("CROWD_OUT", &out)
        .env("XDG_STATE_HOME", dir.path())
        .env("XDG_CACHE_HOME", dir.path())
        .spawn()
        .expect("start nvim");
    let deadline = std::time::Instant::now() + Duration::from_secs(60);
    while child.try_wait().unwrap().is_none() {
        if std::time::Instant::now() > deadline {
            let _ = child.kill();
            panic!("nvim did not finish in 60 s");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    let got = std::fs::read_to_string(&out).expect("the script wrote its diagnostics");
    let got: Vec<&str> = got.lines().collect();
    // what `crowdspec compile` says about the same file
    let d = compile_file(&file, &CompileOptions::default()).unwrap_err();
    let mut want: Vec<String> = d
        .iter()
        .map(|x| {
            let msg = match &x.hint {
                Some(h) => format!("{} | hint: {h}", x.message),
                None => x.message.clone(),
            };
            format!("{}:{}:{}", x.line - 1, x.column - 1, msg)
        })
        .collect();
    want.sort();
    assert_eq!(want.len(), 2, "{want:?}");
    assert_eq!(got, want);
}
