"""Regenerate docs/config.md from the config models: python docs/gen_config_md.py"""
from mine_o3d import config as C
from pydantic import BaseModel
import typing
lines=["# Config reference","","Every key of a trajectory YAML, with its default. Unknown keys are errors.",
"Ranges are `[min, max]`. Generated from `mine_o3d/config.py`.",""]
def typename(a):
    s=str(a)
    if s.startswith("<class"): return a.__name__
    if "PipeObject" in s: return "list of objects"
    if "Literal" in s: return " \\| ".join(repr(x) for x in typing.get_args(a))
    if "list[float]" in s and "Optional" in s: return "[min, max] or null"
    if "list[float]" in s and "min_length=3" in s: return "list of [x, y, z]"
    if "list[float]" in s: return "[min, max]"
    if "Annotated[int" in s: return "[cols, rows] or null"
    if "Optional[float]" in s or "float | None" in s: return "float or null"
    return s
def walk(model, prefix):
    sub=[]
    lines.append(f"## `{prefix or '(top level)'}`"); lines.append("")
    lines.append("| key | type | default | meaning |"); lines.append("|---|---|---|---|")
    for n,f in model.model_fields.items():
        key=f.alias or n
        ann=f.annotation
        m=None
        for cand in [ann]+list(getattr(ann,'__args__',())):
            if isinstance(cand,type) and issubclass(cand,BaseModel): m=cand
        d=f.default
        if isinstance(d,BaseModel): d="(see below)"
        if str(d)=="PydanticUndefined": d="required"
        lines.append(f"| `{key}` | `{typename(ann) if not m else m.__name__}` | `{d}` | {f.description or ''} |")
        if m: sub.append((m, f"{prefix+'.' if prefix else ''}{key}"))
    lines.append("")
    for m,p in sub: walk(m,p)
walk(C.Config,"")
lines.append("## `objects[i]` by class"); lines.append("")
for name,m in C._CLASS_MODELS.items():
    walk(m, f"objects[i] (class: {name})")
open("docs/config.md","w").write("\n".join(lines)+"\n")
