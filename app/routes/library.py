"""Routes of the genome library: shipped (read-only) and saved genomes, upload, download,
delete (``app.library``)."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, JSONResponse

from app.errors import TooLarge
from app.library import MAX_UPLOAD_BYTES, check_file_name, is_study_folder
from app.routes.deps import LabDep, LibraryDep

router = APIRouter(prefix="/api/library", tags=["library"])


@router.get("", summary="The genome library: shipped (read-only) and saved genomes with their "
                        "metadata")
def library(lab: LabDep, lib: LibraryDep):
    """Folders, the upload limit, the loaded genome and every genome's metadata."""
    return {"shipped_folder": str(lib.folder), "saved_folder": str(lib.saved),
            "shipped_is_study": is_study_folder(lib.folder),
            "max_upload_bytes": MAX_UPLOAD_BYTES, "current": lab.genome_name,
            "genomes": lib.listing()}


@router.post("", status_code=201,
             summary="Upload a genome file: the request body is the file, ?filename=NAME.json",
             description="The file is checked exactly as loading it would be (format and "
                         "model version, network kind, bit count, parameters, conditions); a "
                         "refused file changes nothing. 400: a bad file name; 409: the name "
                         "is taken; 413: larger than the limit; 422: not a usable genome.")
async def upload(request: Request, lib: LibraryDep,
                 filename: str = Query(..., description="the file's name, NAME.json")):
    """The new genome's metadata (201)."""
    name = check_file_name(filename)
    await run_in_threadpool(lib.check_new, name)
    too_large = (f"{filename}: more than {MAX_UPLOAD_BYTES} bytes, the most a genome file "
                 "may hold; nothing was saved")
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > MAX_UPLOAD_BYTES:
        raise TooLarge(too_large)  # refused before reading a byte of it
    data = bytearray()
    async for chunk in request.stream():  # a body without a length: stop at the limit
        data += chunk
        if len(data) > MAX_UPLOAD_BYTES:
            raise TooLarge(too_large)
    entry = await run_in_threadpool(lib.add, filename, bytes(data))
    return JSONResponse(status_code=201, content=entry)


@router.get("/{name}", summary="One genome's metadata")
def library_entry(name: str, lib: LibraryDep):
    """Its metadata (404: no such genome)."""
    return lib.entry(name)


@router.get("/{name}/file", summary="Download a genome file")
def library_file(name: str, lib: LibraryDep):
    """The file, as an attachment."""
    path = lib.file_path(name)
    filename = name.replace(":", "-") + ".json"  # run:RUN:GEN -> run-RUN-GEN.json
    return FileResponse(path, media_type="application/json", filename=filename)


@router.delete("/{name}", summary="Delete a saved genome (shipped ones are read-only)")
def library_delete(name: str, lab: LabDep):
    """Which genome was deleted, and ``loaded``: the genome the lab moved to where the one
    deleted was loaded (the default genome), else null."""
    return {"deleted": name, "loaded": lab.delete_genome(name)}
