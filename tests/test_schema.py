"""The codeless schema: committed plugin files match the source; registration and fallbacks."""

import json

import pytest
from conftest import REPO_ROOT
from pxr import Sdf, Usd, UsdGeom

import usdcloth
from usdcloth.schemagen import generate


def test_committed_plugin_matches_schema_source():
    generated = generate(REPO_ROOT / "schemas" / "schema.usda")
    for name, text in generated.items():
        committed = (REPO_ROOT / "plugins" / "usd" / name).read_text()
        assert committed == text, f"plugins/usd/{name} is stale: run python -m usdcloth.schemagen"


def test_installed_plugin_is_the_committed_one():
    # Whether usdcloth runs from a wheel or the source tree, it registers these files.
    for name in ("plugInfo.json", "generatedSchema.usda"):
        assert (usdcloth.plugin_dir() / name).read_text() == (REPO_ROOT / "plugins" / "usd" / name).read_text()


def test_plug_info_declares_three_single_apply_schemas():
    info = json.loads((REPO_ROOT / "plugins" / "usd" / "plugInfo.json").read_text())
    types = info["Plugins"][0]["Info"]["Types"]
    assert {t["schemaIdentifier"] for t in types.values()} == {"ClothAPI", "ClothColliderAPI", "ClothSceneAPI"}
    assert all(t["schemaKind"] == "singleApplyAPI" for t in types.values())


@pytest.mark.parametrize("schema", ["ClothAPI", "ClothColliderAPI", "ClothSceneAPI"])
def test_schemas_are_registered(schema):
    assert Usd.SchemaRegistry().FindAppliedAPIPrimDefinition(schema) is not None


def test_cloth_api_fallbacks_and_variability():
    stage = Usd.Stage.CreateInMemory()
    prim = UsdGeom.Mesh.Define(stage, "/Cloth").GetPrim()
    assert prim.ApplyAPI("ClothAPI") and prim.HasAPI("ClothAPI")
    expected = {
        "cloth:density": 0.15, "cloth:stretchCompliance": 0.0, "cloth:bendCompliance": 1.0,
        "cloth:damping": 0.1, "cloth:thickness": -1.0, "cloth:friction": 0.5, "cloth:selfCollision": False,
    }
    for name, value in expected.items():
        attr = prim.GetAttribute(name)
        assert attr.Get() == pytest.approx(value), name
        assert attr.GetVariability() == Sdf.VariabilityUniform, name
        assert "Units:" in attr.GetDocumentation(), name
    assert list(prim.GetAttribute("cloth:pinnedPoints").Get()) == []


def test_scene_and_collider_fallbacks():
    stage = Usd.Stage.CreateInMemory()
    scope = stage.DefinePrim("/Settings", "Scope")
    scope.ApplyAPI("ClothSceneAPI")
    assert scope.GetAttribute("cloth:substeps").Get() == 10
    assert scope.GetAttribute("cloth:iterations").Get() == 1
    assert scope.GetAttribute("cloth:solver").Get() == "gaussSeidel"
    assert list(scope.GetAttribute("cloth:solver").GetMetadata("allowedTokens")) == ["gaussSeidel", "jacobi"]
    assert scope.GetAttribute("cloth:contactStrainLimit").Get() is True
    assert scope.GetAttribute("cloth:coarseProlongation").Get() is True
    ball = UsdGeom.Sphere.Define(stage, "/Ball").GetPrim()
    ball.ApplyAPI("ClothColliderAPI")
    assert ball.GetAttribute("cloth:collider:thickness").Get() == 0.0
    assert ball.GetAttribute("cloth:collider:friction").Get() == pytest.approx(0.5)
    volume = ball.GetAttribute("cloth:collider:meshVolume")
    assert volume.Get() == "auto" and list(volume.GetMetadata("allowedTokens")) == ["auto", "solid", "shell"]


def test_cloth_applies_only_to_meshes_and_colliders_only_to_gprims():
    stage = Usd.Stage.CreateInMemory()
    sphere = UsdGeom.Sphere.Define(stage, "/Ball").GetPrim()
    xform = UsdGeom.Xform.Define(stage, "/Group").GetPrim()
    assert not sphere.CanApplyAPI("ClothAPI")
    assert sphere.CanApplyAPI("ClothColliderAPI")
    assert not xform.CanApplyAPI("ClothColliderAPI")


def test_a_plain_install_carries_the_plugin_inside_the_package(tmp_path):
    """Run from outside the source tree, an installed usdcloth finds its plugin in the package."""
    import subprocess
    import sys
    from pathlib import Path

    probe = ("import usdcloth; from pxr import Usd; print(usdcloth.__file__); print(usdcloth.plugin_dir()); "
             "print(Usd.SchemaRegistry().FindAppliedAPIPrimDefinition('ClothAPI') is not None)")
    result = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, capture_output=True, text=True,
                            check=True)
    package_file, plugin, registered = result.stdout.split()
    package_dir = Path(package_file).parent
    if package_dir == REPO_ROOT / "usdcloth":
        pytest.skip("editable install: the plugin is read from the source tree's plugins/usd")
    assert Path(plugin) == package_dir / "usd_plugin" and registered == "True"


def test_usdcloth_env_lets_a_plain_usd_process_find_the_schema(tmp_path, run_cli):
    import os
    import subprocess
    import sys

    code, out, _ = run_cli("env")
    assert code == 0 and out.startswith('export PXR_PLUGINPATH_NAME="')
    # A process that never imports usdcloth, like usdview: the printed setting registers the schema.
    environment = dict(os.environ)
    environment.pop("PXR_PLUGINPATH_NAME", None)
    probe = "from pxr import Usd; print(Usd.SchemaRegistry().FindAppliedAPIPrimDefinition('ClothAPI') is not None)"
    shell = f"{out.strip()}; {sys.executable} -c \"{probe}\""
    result = subprocess.run(["bash", "-c", shell], cwd=tmp_path, env=environment, capture_output=True, text=True)
    assert result.stdout.strip() == "True", result.stderr
    without = subprocess.run([sys.executable, "-c", probe], cwd=tmp_path, env=environment, capture_output=True,
                             text=True)
    assert without.stdout.strip() == "False"
