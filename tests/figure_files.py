"""What the figure tests read out of written figures (shared by the run plots and the study figures)."""

from __future__ import annotations

from pathlib import Path

from pypdf import PdfReader


def pdf_vector_facts(path: Path) -> dict:
    """Images (anywhere, nested forms included), embedded font files and the text of a one-page PDF."""
    reader = PdfReader(path)
    page = reader.pages[0]
    images, fonts, seen = [], [], set()

    def walk(resources) -> None:
        resources = resources.get_object() if resources is not None else {}
        for name, ref in (resources.get("/XObject") or {}).items():
            obj = ref.get_object()
            if id(obj) in seen:
                continue
            seen.add(id(obj))
            if obj.get("/Subtype") == "/Image":
                images.append((name, int(obj["/Width"]), int(obj["/Height"])))
            elif obj.get("/Subtype") == "/Form":
                walk(obj.get("/Resources"))
        for ref in (resources.get("/Font") or {}).values():
            font = ref.get_object()
            descriptors = [d.get_object().get("/FontDescriptor") for d in font.get("/DescendantFonts", [])]
            descriptors.append(font.get("/FontDescriptor"))
            for d in descriptors:
                if d is not None:
                    d = d.get_object()
                    fonts.append((font["/BaseFont"], next((k for k in ("/FontFile", "/FontFile2", "/FontFile3")
                                                           if k in d), None)))

    walk(page.get("/Resources"))
    box = page.mediabox
    return {"pages": len(reader.pages), "images": images, "fonts": fonts, "text": page.extract_text(),
            "size_pt": (float(box.width), float(box.height))}
