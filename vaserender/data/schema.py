"""The typed columns of a dataset's tables: Arrow types, Hugging Face features, descriptions.

One list of :class:`Column` per table (:func:`image_columns`, :func:`vase_columns`) says
what each column holds and how it is typed. From it come:

- the Arrow schema of ``images.parquet`` and ``vases.parquet``: class labels
  dictionary-encoded (every reader sees their names; the dictionary is the label
  order), descriptions in each field's metadata;
- the Arrow schema of the ImageFolder metadata files: class labels as int64 with the
  features in the ``huggingface`` schema metadata, which ``datasets`` reads;
- the features of the card's YAML front matter (``dataset_info.features``).

Types: :class:`Value` (``string``, ``bool``, ``int64``, ``float32``, ``float64``),
:class:`Label` (a class label), :class:`Struct`, :class:`Sequence` (fixed length) and
:class:`ImagePath` (a ``file_name`` or ``<name>_file_name`` column, an image feature
named ``image`` or ``<name>`` once ``datasets`` loads it).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from typing import Any, Iterable, Sequence as Seq, Union

from vaserender.core.measures import MEASURE_NAMES
from vaserender.core.profile import N_NODES
from vaserender.core.genotype import N_BREAKS, N_GENES

ORIENTATION_NAMES = ("upright", "inverted")
#: Raw measures carry the count of characteristic points too.
RAW_FIELDS = MEASURE_NAMES + ("n_points",)


@dataclass(frozen=True, kw_only=True)
class Value:
    dtype: str


@dataclass(frozen=True, kw_only=True)
class Label:
    names: tuple[str, ...]


@dataclass(frozen=True, kw_only=True)
class Struct:
    fields: tuple[tuple[str, "Type"], ...]


@dataclass(frozen=True, kw_only=True)
class Sequence:
    item: "Type"
    length: int


@dataclass(frozen=True, kw_only=True)
class ImagePath:
    """A path to an image, relative to the table's folder."""


Type = Union[Value, Label, Struct, Sequence, ImagePath]


@dataclass(frozen=True, kw_only=True)
class Column:
    name: str
    type: Type
    description: str


def struct_of(names: Iterable[str], dtype: str) -> Struct:
    return Struct(fields=tuple((n, Value(dtype=dtype)) for n in names))


def image_feature_name(column: str) -> str:
    """What ``datasets`` calls the image feature of a path column: ``image`` or the prefix."""
    return "image" if column == "file_name" else column.removesuffix("_file_name")


# ----------------------------------------------------------------- the tables


def _shape_columns(how: str) -> list[Column]:
    return [
        Column(name="x", type=Sequence(item=Value(dtype="float64"), length=N_GENES),
               description=f"the {N_GENES} genes (Bezier control radii, base to rim) of the genotype {how}"),
        Column(name="breaks", type=Sequence(item=Value(dtype="int64"), length=N_BREAKS),
               description=f"the {N_BREAKS} break genes (1-based node of a corner, 0 for none) {how}"),
        Column(name="radius", type=Sequence(item=Value(dtype="float64"), length=N_NODES),
               description=f"radius of the {N_NODES}-node profile after the embryology, base to rim, model units, {how}"),
        Column(name="height", type=Sequence(item=Value(dtype="float64"), length=N_NODES),
               description=f"height of each of the {N_NODES} nodes, base (0) to rim (5), model units, {how}"),
        Column(name="corner", type=Sequence(item=Value(dtype="bool"), length=N_NODES),
               description=f"whether each of the {N_NODES} nodes is a corner (a break), {how}"),
    ]


def _measure_columns(view: str) -> list[Column]:
    return [
        Column(name="measures", type=struct_of(RAW_FIELDS, "float32"),
               description=f"the raw aesthetic measures of {view} (SPEC section 4) and n_points"),
        Column(name="standardised", type=struct_of(MEASURE_NAMES, "float32"),
               description=f"the measures of {view} after (M - mean) / std"),
        Column(name="measure_version", type=Value(dtype="int64"),
               description="version of the measure definitions (vaserender.core.measures.MEASURE_VERSION)"),
        Column(name="style_score", type=Value(dtype="float64"),
               description="style score S under the job's weights (the same both ways up)"),
        Column(name="orientation_score", type=Value(dtype="float64"),
               description=f"orientation score O of {view} under the job's weights"),
        Column(name="preferred_orientation", type=Label(names=ORIENTATION_NAMES),
               description="the way up of the vase (as stored) with the higher orientation score"),
    ]


def image_columns(software: Iterable[str], extra: Seq[Column] = ()) -> list[Column]:
    """Columns of an image row; ``software``: the package names of the job's versions."""
    text, integer = Value(dtype="string"), Value(dtype="int64")
    return [
        Column(name="file_name", type=ImagePath(), description="the PNG image"),
        Column(name="image_id", type=text, description="<vase_id>_<orientation>, unique in the dataset"),
        Column(name="vase_id", type=text, description="content hash of the genotype as stored"),
        Column(name="orientation", type=Label(names=ORIENTATION_NAMES), description="the way up this image shows the vase"),
        Column(name="split", type=text, description="train, validation or test (both images of a vase share it)"),
        Column(name="source", type=text, description="where the vase came from: random, evolved, birkhoff, map-elites, control or file"),
        *_shape_columns("as shown (flipped for the inverted image)"),
        *_measure_columns("the vase as shown"),
        Column(name="is_preferred_orientation", type=Value(dtype="bool"),
               description="whether this image shows the vase its preferred way up"),
        Column(name="studio", type=text, description="studio of the render"),
        Column(name="quality", type=text, description="quality preset of the render"),
        Column(name="size", type=integer, description="image side in pixels"),
        Column(name="job_seed", type=integer, description="seed of the job"),
        Column(name="item_index", type=integer, description="index of the vase in the job"),
        Column(name="render_seed", type=integer, description="seed of this image's render"),
        Column(name="weights_name", type=text, description="the weights behind the scores: a preset name or a file"),
        Column(name="weights", type=struct_of(MEASURE_NAMES, "float64"), description="the weight of every measure"),
        Column(name="software", type=struct_of(software, "string"), description="versions of the software that made the dataset"),
        *extra,
    ]


def vase_columns() -> list[Column]:
    """Columns of a vase row: the vase as stored (its upright view) and its two images."""
    text = Value(dtype="string")
    return [
        Column(name="vase_id", type=text, description="content hash of the genotype as stored"),
        Column(name="item_index", type=Value(dtype="int64"), description="index of the vase in the job"),
        Column(name="source", type=text, description="where the vase came from"),
        Column(name="split", type=text, description="train, validation or test"),
        *_shape_columns("as stored (upright)"),
        *_measure_columns("the vase as stored (upright)"),
        Column(name="max_radius", type=Value(dtype="float64"), description="widest radius of the profile, model units"),
        Column(name="upright_file_name", type=ImagePath(), description="the upright image"),
        Column(name="inverted_file_name", type=ImagePath(), description="the inverted image"),
    ]


# ----------------------------------------------------------------- Arrow


def arrow_type(t: Type, *, labels: str) -> Any:
    """The Arrow type of ``t``; ``labels``: ``"dictionary"`` (names) or ``"int"`` (int64 codes)."""
    import pyarrow as pa

    if isinstance(t, Value):
        return {"string": pa.string(), "bool": pa.bool_(), "int64": pa.int64(), "float32": pa.float32(),
                "float64": pa.float64()}[t.dtype]
    if isinstance(t, Label):
        return pa.dictionary(pa.int8(), pa.string()) if labels == "dictionary" else pa.int64()
    if isinstance(t, Struct):
        return pa.struct([pa.field(n, arrow_type(s, labels=labels)) for n, s in t.fields])
    if isinstance(t, Sequence):
        return pa.list_(arrow_type(t.item, labels=labels), t.length)
    return pa.string()


def arrow_schema(columns: Seq[Column], *, labels: str) -> Any:
    """The Arrow schema of a table; with ``labels="int"`` it carries the Hugging Face features."""
    import pyarrow as pa

    fields = [pa.field(c.name, arrow_type(c.type, labels=labels), metadata={"description": c.description})
              for c in columns]
    metadata = {"vaserender": json.dumps({"columns": {c.name: c.description for c in columns}})}
    if labels == "int":
        metadata["huggingface"] = json.dumps({"info": {"features": {c.name: hf_feature(c.type) for c in columns}}})
    return pa.schema(fields, metadata=metadata)


def arrow_table(rows: Seq[dict], columns: Seq[Column], *, labels: str) -> Any:
    """The typed table of ``rows`` (dicts with every column; labels given by name)."""
    import pyarrow as pa

    schema = arrow_schema(columns, labels=labels)
    arrays = []
    for c, f in zip(columns, schema):
        values = [r[c.name] for r in rows]
        if isinstance(c.type, Label):
            codes = pa.array([c.type.names.index(v) for v in values], type=pa.int8() if labels == "dictionary" else pa.int64())
            arrays.append(pa.DictionaryArray.from_arrays(codes, pa.array(c.type.names)) if labels == "dictionary" else codes)
        else:
            arrays.append(pa.array(values, type=f.type))
    return pa.Table.from_arrays(arrays, schema=schema)


# ----------------------------------------------------------------- Hugging Face


def hf_feature(t: Type) -> Any:
    """``t`` in the JSON form of ``datasets.Features.to_dict()`` (an image path stays a string)."""
    if isinstance(t, Value):
        return {"dtype": t.dtype, "_type": "Value"}
    if isinstance(t, Label):
        return {"names": list(t.names), "_type": "ClassLabel"}
    if isinstance(t, Struct):
        return {n: hf_feature(s) for n, s in t.fields}
    if isinstance(t, Sequence):
        return {"feature": hf_feature(t.item), "length": t.length, "_type": "List"}
    return {"dtype": "string", "_type": "Value"}


def _yaml_type(t: Type) -> dict[str, Any]:
    if isinstance(t, Value):
        return {"dtype": t.dtype}
    if isinstance(t, ImagePath):
        return {"dtype": "image"}
    if isinstance(t, Label):
        return {"dtype": {"class_label": {"names": {str(i): n for i, n in enumerate(t.names)}}}}
    if isinstance(t, Struct):
        return {"struct": [{"name": n, **_yaml_type(s)} for n, s in t.fields]}
    return {"list": _yaml_type(t.item)["dtype"], "length": t.length}


def card_features(columns: Seq[Column]) -> list[dict[str, Any]]:
    """``dataset_info.features`` of the card: the features ``datasets`` loads from ImageFolder metadata."""
    return [{"name": image_feature_name(c.name) if isinstance(c.type, ImagePath) else c.name, **_yaml_type(c.type)}
            for c in columns]
