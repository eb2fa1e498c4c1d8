"""Make the copied crates of one version stand-alone packages named
shearcell-<crate>-<name>: workspace settings spelled out from the root
Cargo.toml, the core dependency pointed at the copy (bench/ab/run.sh)."""
import re
import sys
import tomllib

root, dst, name = sys.argv[1:]
with open(root, "rb") as f:
    workspace = tomllib.load(f)["workspace"]
package = workspace["package"]
deps = {}
with open(root) as f:
    text = f.read()
section = text.split("[workspace.dependencies]", 1)[1].split("\n[", 1)[0]
for line in section.strip().splitlines():
    key, value = line.split("=", 1)
    deps[key.strip()] = value.strip()
for crate in ["core", "models", "diagnostics"]:
    path = f"{dst}/{crate}/Cargo.toml"
    with open(path) as f:
        s = f.read()
    s = s.replace(f'name = "shearcell-{crate}"', f'name = "shearcell-{crate}-{name}"')
    for key in ["version", "edition", "license"]:
        s = s.replace(f"{key}.workspace = true", f'{key} = "{package[key]}"')
    s = s.replace(
        "shearcell-core.workspace = true",
        f'shearcell-core = {{ package = "shearcell-core-{name}", path = "../core" }}',
    )
    s = re.sub(r"^([\w-]+)\.workspace = true$", lambda m: f"{m[1]} = {deps[m[1]]}", s, flags=re.M)
    s = s.split("\n[lints]")[0] + "\n"
    with open(path, "w") as f:
        f.write(s)
